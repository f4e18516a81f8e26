# Paper 001's scheme as the Furuta rig's YAML states it: the energy swing-up and an LQR balance
# on the measured states, no observer. Named so that it stays comparable when the rig's
# defaults change. Use beside a rig's file:
#   --params-file furuta.yaml --params-file controllers/energy_lqr.yaml
/**:
  ros__parameters:
    controller:
      observer: false
      balance_law: lqr
      q_weights: [5.0, 50.0, 0.1, 0.5]
