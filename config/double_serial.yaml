# SERIAL rotary double pendulum (arm, inner rod, outer rod) of paper 002 (Fu et al. 2019), with
# the README's ERRATA applied: full arm row of M, rod angles absolute from the upward vertical.
# Paper 002 gives NO numbers (they are in its ref. [11]).  EVERY VALUE BELOW IS ASSUMED: a
# plausible lab rig with two 0.3 m aluminium rods (uniform: J = m L^2 / 12), an encoder between
# them, a 0.2 m arm, driven by a current-mode servo amplifier (torque = K_T K_A V; the current
# loop cancels back-EMF, which is what makes the paper's "arm acceleration is the input"
# idealisation realisable).
# Only what describes this rig or is tuned for it; every other key takes its schema default.
# All keys with description, unit, range, default and resolved value:
#   ros2 run rotpend_ros params --config <this file>
/**:
  ros__parameters:
    plant:
      type: double_serial
      g: 9.81
      j0: 4.0e-3                # arm + hub + rotor about the vertical, kg m^2 (assumed)
      l0: 0.20                  # arm length L0, m (assumed)
      m1: 0.10                  # inner rod, kg (assumed)
      l1: 0.15                  # inner rod centre of mass, m (assumed: uniform rod)
      link1: 0.30               # inner rod length L1, m (assumed)
      j1: 7.5e-4                # = m1 L1^2 / 12 (assumed uniform rod)
      m2: 0.08                  # outer rod, kg (assumed)
      l2: 0.15                  # m (assumed: uniform 0.3 m rod)
      j2: 6.0e-4                # = m2 (2 l2)^2 / 12
      mb: 0.05                  # encoder at the outer joint, kg (assumed)
      c0: 1.0e-3                # arm viscous, N m s/rad (assumed)
      c1: 1.0e-4                # arm-inner joint, N m s/rad (assumed)
      c2: 1.0e-4                # inner-outer joint (acts on th2_dot - th1_dot), assumed
      arm_coulomb: 0.0
      rod_coulomb: 0.0
    actuator:
      type: current_amplifier
      k_t: 0.25                 # N m/A (assumed geared servo motor)
      k_a: 1.0                  # A/V (assumed)
      current_limit: 12.0       # A (assumed): 3 N m peak
      voltage_limit: 12.0       # V
    controller:
      q_weights: [2.0, 100.0, 300.0, 0.5, 2.0, 5.0]
      r_weight: 1.0
      target: [0.0, 0.0]
      swing_off_deg: 0.0        # never coast: the double pendulum needs control all the way
      catch_deg: 10.0
      catch_rate_limit: 5.0
      arm_soft_limit: 6.0
      arm_soft_gain: 1.0
      arm_hard_limit: 20.0
      # Planned minimum-effort swing-up of the paper's acceleration-input model (hanging rest
      # to upright rest in `duration`), tracked by time-varying LQR through partial feedback
      # linearisation.  Measured in the core simulation with these values: caught at 1.46 s,
      # peak arm excursion 137 deg (the arm must turn freely by +-140 deg: slip ring or cable
      # slack), commands saturate at the 12 V / 3 N m limit for short spells; tolerates
      # +-5 % rod mass, +20 % arm inertia and added Coulomb friction, NOT 5x joint viscosity.
    swing_up:
      track_r_weight: 0.1       # 1/(rad/s^2)^2: tighter tracking of the plan (`score` at +-5 %
                                # model error: README; chosen on seeds 7 and 3, not 0)
