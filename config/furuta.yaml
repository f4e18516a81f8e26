# Single rotary inverted pendulum (Furuta) of paper 001 (Awtar et al., Mechatronics 12, 2002),
# with the README's ERRATA applied.  Usable by every node: `--ros-args --params-file furuta.yaml`.
# Only what describes this rig or is tuned for it; every other key takes its schema default.
# All keys with description, unit, range, default and resolved value:
#   ros2 run rotpend_ros params --config <this file>
/**:
  ros__parameters:
    plant:
      type: furuta
      g: 9.81
      rotor_inertia: 4.1e-5     # J, kg m^2 (added to the arm, ERRATA)
      m1: 0.911
      l11: -0.01                # counterweighted arm: CM behind the pivot (intentional)
      l1: 0.210
      i1z: 0.0169
      m2: 0.1326
      l21: 0.1885
      i2x: 3.5374e-3
      i2y: 0.0                  # the paper's parameter file uses 0 (computed 2.8457e-5)
      i2z: 3.5430e-3
      motor_viscous: 0.0
      motor_coulomb: 0.0124
      arm_viscous: 0.0
      arm_coulomb: 0.0368
      pendulum_viscous: 2.0e-4
      pendulum_coulomb: 1.8e-4
    actuator:
      type: current_amplifier
      k_t: 0.0833               # N m/A (paper)
      k_a: 1.0                  # A/V: ASSUMED, paper 001 gives no value for the amplifier gain
      current_limit: 10.0       # A: ASSUMED
      voltage_limit: 10.0       # V: command range of the amplifier input
    # The default controller is config/controllers/multi_model.yaml's (score: doc/results):
    # the planned swing-up, a Kalman-filtered balance whose LQR gains hold +-30 % of every
    # plant and actuator parameter and up to two more samples of delay, and a stiff arm once
    # settled.  The scheme of paper 001 stays comparable as controllers/energy_lqr.yaml.
    controller:
      observer: true
      observer_coordinates: absolute
      observer_engage_deg: 3.0
      observer_input_noise: 2.0
      balance_law: lqr
      q_weights: [5.0, 50.0, 30.0, 1.0]
      r_weight: 5.0
      settled_q_weights: [200.0, 50.0, 30.0, 1.0]
      settled_blend_s: 2.0      # the stiff arm blended in over 2 s (a switch at once leaned
                                # off-model plants' pendulums beyond 2 deg)
      design_uncertainty: 0.3   # the gains hold +-30 % of every parameter (robust_lqr.py)
      design_delay_samples: 2   # and up to 2 samples of delay more than the timing's
      catch_arm_deceleration: 30.0  # rad/s^2: the arm reference brakes the catch's arm speed
    swing_up:
      law: planned
      accel_limit: 45.0         # rad/s^2
      adapt_step: 0.02          # J: E0 up after a swing turning short of the catch, down
                                # after a pass over the top
      adapt_max: 0.1            # J, either way
      adapt_hysteresis_deg: 2.0
      adapt_fall_factor: 2.0
