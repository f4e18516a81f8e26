# 'robust' with the planned swing-up (swing_up.law: planned): tracked from hanging rest, the
# energy law wherever no plan fits. That fallback starts mid-swing, far from the energy its
# nominal target assumes: it adapts twice as fast, on the pendulum angle (the measured rate's
# sign changes on a noisy encoder faked turning points), and a lost catch lowers the target by
# two steps. The catch keeps robust's soft arm (a stiff one lost catches under model error);
# once settled, a stiff arm takes the arm back to its zero. Chosen on score draws of seeds 7
# and 3 (Furuta rig).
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
      settled_blend_s: 0.0
      design_uncertainty: 0.0   # the nominal design
      design_delay_samples: 0
    swing_up:
      law: planned
      adapt_step: 0.02
      adapt_max: 0.1
      adapt_hysteresis_deg: 2.0
      adapt_fall_factor: 2.0
