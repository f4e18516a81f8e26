# Single rotary inverted pendulum (Furuta) of paper 001 (Awtar et al., Mechatronics 12, 2002),
# with seeds/ERRATA.md applied.  Usable by every node: `--ros-args --params-file furuta.yaml`.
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
    timing:
      sample_rate_hz: 500.0
      command_delay_samples: 1
      substeps: 4
    sensing:
      counts_per_rev: 2048
      velocity_cutoff_hz: 50.0
      noise_std_rad: 0.0
      seed: 1
    controller:
      q_weights: [5.0, 50.0, 0.1, 0.5]
      r_weight: 5.0
      swing_off_deg: 25.0       # paper 001: swing-up off inside +-25 deg
      catch_deg: 20.0           # paper 001: balance on inside +-20 deg
      fall_deg: 30.0
      arm_soft_limit: 3.0
      arm_soft_gain: 20.0
      arm_hard_limit: 12.0
      arm_return_rate: 0.5
      catch_arm_deceleration: 30.0  # rad/s^2: the arm reference brakes the catch's arm speed
      observer: false           # Kalman-filtered balance states (see README)
      friction_compensation: 1.0
      autostart: true
      executor: events
    swing_up:
      law: energy_pfl           # or energy_volts: paper 001 eq 22 as printed
      gain: 60.0                # V/J, energy_volts (the swing-up "K_A" of eq 22, not the amplifier)
      accel_gain: 200.0         # rad/s^2 per J, energy_pfl
      accel_limit: 45.0         # rad/s^2
      arm_kp: 4.0               # 1/s^2
      arm_kd: 2.0               # 1/s
      energy_offset: 0.02       # J
      adapt_step: 0.01          # J: E0 up after a swing turning short of the catch, down
                                # after a pass over the top (Monte Carlo: README)
      adapt_max: 0.04           # J, either way
      adapt_miss_deg: 20.0      # = catch_deg
    simulator:
      lockstep: false
      lockstep_timeout: 0.05
