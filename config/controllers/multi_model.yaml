# The Furuta rig's default (config/furuta.yaml): 'planned' with LQR gains designed over 32
# models sampled from +-30 % of every plant and actuator parameter and 1 to 3 samples of
# command delay, the encoder's quantisation weighed in (core/control/robust_lqr.py), for the
# catch and the settled balance alike; the settled (stiff-arm) gains are blended in over 2 s.
# Named so that it stays comparable when the rig's defaults change.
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
      settled_q_weights: [200.0, 50.0, 30.0, 1.0]
      settled_blend_s: 2.0
      design_uncertainty: 0.3
      design_delay_samples: 2
    swing_up:
      law: planned
      adapt_step: 0.02
      adapt_max: 0.1
      adapt_hysteresis_deg: 2.0
      adapt_fall_factor: 2.0
