# Paper 001's scheme: the energy swing-up and an LQR balance on the measured states, no
# observer, designed on the nominal model; every key the rig's default (multi_model) sets is
# set back. Named so that it stays comparable when the rig's defaults change. Use beside a
# rig's file:
#   --params-file furuta.yaml --params-file controllers/energy_lqr.yaml
/**:
  ros__parameters:
    controller:
      observer: false
      observer_coordinates: reference
      observer_engage_deg: 0.0
      observer_input_noise: 0.5
      balance_law: lqr
      q_weights: [5.0, 50.0, 0.1, 0.5]
      r_weight: 5.0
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
