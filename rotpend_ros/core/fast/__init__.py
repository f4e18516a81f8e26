"""Fast forms of the core for studies and benchmarks: compiled plant kernels, a fast Rig and a
batched closed-loop simulation (all draws of a study stepped together).

The reference models in rotpend_ros/core/plants stay the one home of the physics; test_fast.py
holds every fast form to them.
"""
