# 'observed' with the arm rate weighted 30 instead of 0.1 in the LQR (pendulum rate 1 instead
# of 0.5) and the filter trusting its model less (2 V of input noise): the slow arm mode that
# model error left under-damped, whose arm accelerations kept the pendulum leaning by 1-2 deg
# and lost catches, is damped. Chosen on score draws of seed 7 and checked on seed 3, never
# on the benchmark's seed 0 (Furuta rig; every other key the rig's default sets set back).
/**:
  ros__parameters:
    controller:
      observer: true
      observer_coordinates: absolute
      observer_engage_deg: 3.0
      observer_input_noise: 2.0
      balance_law: lqr
      q_weights: [5.0, 50.0, 30.0, 1.0]
      r_weight: 5.0
      settled_q_weights: [5.0, 50.0, 30.0, 1.0]  # = q_weights: no stiffer arm once settled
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
