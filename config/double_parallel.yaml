# Rotary double pendulum, two pendulums in PARALLEL on one disc: paper 000 (Pakdeepattarakorn et
# al.), Table 1 in SI units, with the README's ERRATA applied.  Objective: pendulum 1 upright,
# pendulum 2 hanging at rest (target [0, pi]).
#
# The paper's motor is WEAK: K_m / R = 0.0025 N m/V (ERRATA: K_m = 0.005 and K_b = 0.001 are not
# even equal as SI constants must be), so a balancing LQR needs far more than the voltage limit.
# `analyze --config config/double_parallel.yaml --equilibrium 0,pi` reports this.  Use
# config/double_parallel_strong.yaml (a stronger motor, stated as such) to run the rig.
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
      k_m: 0.005                # N m/A (Table 1)
      k_b: 0.001                # V s/rad (Table 1)
      resistance: 2.0           # ohm (Table 1)
      gear_ratio: 1.0           # direct drive (paper: disc attached directly to the motor)
      voltage_limit: 12.0       # V: ASSUMED, the paper states no supply voltage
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
