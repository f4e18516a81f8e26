"""The topic contract's names, in one place (relative: a rig is a namespace; diagnostics and
the simulated clock are absolute). Pure strings, so the core's readers of recordings use them
too; rotpend_ros.ros.contract adds the QoS of each."""

#: sensor_msgs/JointState per sample, from driver_node or simulator_node
JOINT_STATES = 'joint_states'
#: std_msgs/Float64 amplifier command in volts, from controller_node
MOTOR_COMMAND = 'motor_command'
#: std_msgs/String controller mode (idle, swing_up, balance, fault), latched
CONTROLLER_MODE = 'controller/mode'
#: std_msgs/String the amplifier's state (armed, disarmed, fault, inactive, unconfigured),
#: latched, from driver_node (simulator_node: armed); controller_node goes idle when it leaves
#: armed
HARDWARE_STATE = 'hardware/state'
#: diagnostic_msgs/DiagnosticArray of every node, about 1 Hz (diagnostic_updater's topic)
DIAGNOSTICS = '/diagnostics'
#: rosgraph_msgs/Clock, simulator_node in lockstep only
CLOCK = '/clock'
