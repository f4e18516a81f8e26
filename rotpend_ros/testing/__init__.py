"""The one harness that tests, benchmarks and campaigns share: start the package's processes
(:mod:`processes`), an emulated-hardware rig of device emulator, pty bridge, driver_node and
controller_node (:mod:`emulated_rig`), the observer node that records the contract topics and
calls the services (:mod:`observer`), the firmware under simavr (:mod:`firmware_sim`), network
namespaces (:mod:`netns`) and the hypervisor's CPU steal, emulated (:mod:`steal`).

Nothing under rotpend_ros/tools imports it: a user's command-line tool starts no test rig.
"""
