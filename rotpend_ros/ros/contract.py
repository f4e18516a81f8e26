"""The topic contract in one place: names and QoS of everything a driver, a simulator and a
controller exchange (the contract table of the docs; never change a meaning).

Names are relative, so a rig is a namespace; diagnostics go to the absolute topic.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

# the names beside their QoS (re-exported for the nodes and tools)
from rotpend_ros.core.topics import (CLOCK, CONTROLLER_MODE, DIAGNOSTICS,  # noqa: F401
                                     HARDWARE_STATE, JOINT_STATES, MOTOR_COMMAND)

#: the loop's subscribers (controller on joint_states, receivers of motor_command) and the
#: motor_command publisher: best effort, depth 1 (the contract)
SENSOR_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE,
                        history=qos_profile_sensor_data.history)
#: joint_states publishers: reliable keep-last, so default-QoS tools (RViz,
#: robot_state_publisher, a plain ``create_subscription(JointState, ..., 10)``) match it too; a
#: best-effort subscriber is unaffected, and keep-last never blocks the publisher.
STATE_PUB_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE,
                           history=qos_profile_sensor_data.history)
#: diagnostics go to the absolute topic whatever the node's namespace (diagnostic_updater's
#: convention, what the aggregators read); hardware_id names the rig
DIAGNOSTICS_TOPIC = DIAGNOSTICS
#: controller/mode: reliable + transient local, so a late subscriber sees the current mode
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
