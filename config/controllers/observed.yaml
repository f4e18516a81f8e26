# The LQR balance on a Kalman filter of the measured states, engaged once the catch is within
# 3 deg of upright (Furuta rig: four-state weights; the energy swing-up and the nominal design,
# every other key the rig's default sets set back).
/**:
  ros__parameters:
    controller:
      observer: true
      observer_coordinates: absolute
      observer_engage_deg: 3.0
      observer_input_noise: 0.5
      balance_law: lqr
      q_weights: [5.0, 50.0, 0.1, 0.5]
      settled_q_weights: [5.0, 50.0, 0.1, 0.5]  # = q_weights: no stiffer arm once settled
      settled_blend_s: 0.0
      settled_return_rate: 0.5
      design_uncertainty: 0.0
      design_delay_samples: 0
    swing_up:
      law: energy_pfl
      adapt_step: 0.01
      adapt_max: 0.04
      adapt_hysteresis_deg: 0.0
      adapt_fall_factor: 1.0
