"""The compiled forms of the core for the nodes, studies and benchmarks: the numba-compiled plant
kernels, a Rig on them (FastRig), the controller law on floats, the closed loop on floats and a
batched closed-loop simulation (all draws of a study stepped together).

The reference models in rotpend_ros/core/plants stay the one home of the physics; test_fast.py
holds every fast form to them.
"""
