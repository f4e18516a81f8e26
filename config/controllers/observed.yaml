# The LQR balance on a Kalman filter of the measured states, engaged once the catch is within
# 3 deg of upright (Furuta rig: four-state weights).
/**:
  ros__parameters:
    controller:
      observer: true
      observer_coordinates: absolute
      observer_engage_deg: 3.0
      observer_input_noise: 0.5
      balance_law: lqr
      q_weights: [5.0, 50.0, 0.1, 0.5]
