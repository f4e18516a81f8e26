# 'observed' with integral action on the arm and a stiffer arm and pendulum (Furuta rig).
/**:
  ros__parameters:
    controller:
      observer: true
      observer_coordinates: absolute
      observer_engage_deg: 3.0
      observer_input_noise: 0.5
      balance_law: lqr_integral
      q_weights: [50.0, 200.0, 0.1, 0.5]
      arm_integral_weight: 20.0
