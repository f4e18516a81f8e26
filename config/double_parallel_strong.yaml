# STRONG-MOTOR variant of config/double_parallel.yaml: rotary double pendulum, two pendulums
# in PARALLEL on one disc, paper 000 (Pakdeepattarakorn et al.), Table 1 in SI units with
# the README's ERRATA applied.  Objective: pendulum 1 upright, pendulum 2 hanging at rest.
#
# The mechanics are Table 1 unchanged; the MOTOR IS NOT THE PAPER'S: a stronger, SI-consistent
# DC motor (K_m = K_b = 0.1, R = 1 ohm: 0.1 N m/V, 40x the paper's) on a 24 V supply, ASSUMED so
# that the rig balances and swings up within its voltage limit.
# Only what describes this rig or is tuned for it; every other key takes its schema default.
# All keys with description, unit, range, default and resolved value:
#   ros2 run rotpend_ros params --config <this file>
/**:
  ros__parameters:
    plant:
      type: double_parallel
      g: 9.8
      j0: 0.06                  # disc, kg m^2
      j1: 0.008                 # pendulum 1 about its centre of mass, kg m^2
      j2: 0.002
      c0: 0.004                 # N m s/rad
      c1: 0.0031
      c2: 0.00088
      m1: 0.25
      m2: 0.13
      l1: 0.24
      l2: 0.13
      disc_radius: 0.172        # L
      disc_coulomb: 0.0         # the paper models viscous friction only
      pendulum_coulomb: 0.0
      paper_inertia_terms: false  # true: the paper's eq 2 without the rods' J sin^2 term
    actuator:
      type: dc_motor            # paper eq 20: tau = K_m (V - K_b a_dot) / R
      k_m: 0.1                  # N m/A: STRONGER MOTOR (assumed, not Table 1)
      k_b: 0.1                  # V s/rad: = K_m, as SI motor constants are
      resistance: 1.0           # ohm (assumed)
      gear_ratio: 1.0           # direct drive (paper: disc attached directly to the motor)
      voltage_limit: 24.0       # V: ASSUMED supply
    sensing:
      velocity_cutoff_hz: 20.0      # 50 Hz: count-quantisation noise x the pendulum-rate gain
                                # saturated 12 % of balance samples (RMS 10.5 V); 20 Hz: none
    controller:
      q_weights: [5.0, 100.0, 500.0, 0.5, 1.0, 20.0]
      r_weight: 1.0
      target: [0.0, 3.141592653589793]
      swing_off_deg: 0.0        # no coast: pendulum 2 must stay damped until the catch
      catch_deg: 25.0
      catch_rate_limit: 6.0
      arm_soft_gain: 1.0
      observer: true            # the balance Kalman filter on the measured states, engaged
      observer_coordinates: absolute  # within 3 deg of the catch, trusting its model as
      observer_engage_deg: 3.0  # `robust` does (2 V input noise): steady RMS command 4.8 ->
      observer_input_noise: 2.0 # 0.5 V, encoder noise 2 counts robust (`score`: README)
      # Energy shaping: pendulum 1 to E0 above upright, pendulum 2 to hanging rest, through the
      # arm acceleration (PFL).  Measured in the core simulation: caught at 4.7 s, balanced
      # within 0.3 deg; also with -10 % pendulum-2 mass (after re-catches) and 0.01 N m disc
      # Coulomb friction; NOT with +10 % pendulum-1 mass or doubled viscous friction (the
      # approach to the top then never enters a catch the LQR holds within 24 V).
    swing_up:
      adapt_step: 0.01          # J: pendulum 1's E0 up after a swing that turns back short of
      adapt_max: 0.05           # the catch, down after a pass over the top (`score` at +-10 %
                                # model error: README; chosen on seeds 7 and 3, not 0)
