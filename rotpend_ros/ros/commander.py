"""A receiver's command topics, one commander at a time (DESIGN.md: One commander).

driver_node and simulator_node take motor_command and joint_commands through
:class:`CommanderInputs`: both topics are read off the executor with each publisher's GID
(ros/command_reader.py), core/command/commander.CommanderGate decides whom to follow, and a
publisher refused is reported once at WARN with its node name and counted in diagnostics.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rotpend_ros.core.command.commander import CommanderGate
from rotpend_ros.core.topics import MOTOR_COMMAND
from rotpend_ros.ros.command_reader import CommandReader, publishers_by_gid
from rotpend_ros.ros.contract import SENSOR_QOS


class CommanderInputs:
    """motor_command and joint_commands of one publisher at a time, on a reader thread.

    Parameters
    ----------
    node : rclpy.node.Node
        The receiver (driver_node or simulator_node).
    joint_commands_topic : str
        io.joint_commands_topic.
    active_input : str
        io.command_input, 'motor_command' or 'joint_commands': only its publishers compete
        for the rig (the other input's messages go to the receiver, which refuses them).
    hold_s : float
        A commander silent this long (s) gives way to the next publisher.
    on_motor_command : callable
        ``on_motor_command(data)`` with the serialised Float64 of the commander.
    on_joint_commands : callable
        ``on_joint_commands(data)`` with the serialised JointState of the commander.
    """

    def __init__(self, node: Node, joint_commands_topic: str, active_input: str,
                 hold_s: float, on_motor_command: Callable[[bytes], None],
                 on_joint_commands: Callable[[bytes], None]) -> None:
        self.node = node
        self.gate = CommanderGate(hold_s)
        # Both topics' callbacks and enable's hand-over run under one lock: the receiver's
        # counters are not shared between threads unguarded.
        self.lock = threading.Lock()
        self.commander_name = ''
        self.reader = CommandReader(node, [
            (Float64, MOTOR_COMMAND, SENSOR_QOS, self._reader_of(
                MOTOR_COMMAND, active_input == 'motor_command', on_motor_command)),
            (JointState, joint_commands_topic, SENSOR_QOS, self._reader_of(
                joint_commands_topic, active_input == 'joint_commands', on_joint_commands)),
        ]).start()

    def _reader_of(self, topic: str, active: bool, handler: Callable[[bytes], None]
                   ) -> Callable[[bytes, bytes], None]:
        if active:
            return lambda data, gid: self._take(topic, data, gid, handler)

        def inactive(data: bytes, gid: bytes) -> None:
            with self.lock:
                handler(data)  # refused and counted as the inactive input
        return inactive

    def _take(self, topic: str, data: bytes, gid: bytes,
              handler: Callable[[bytes], None]) -> None:
        with self.lock:
            before = self.gate.commander
            follow, first_refusal = self.gate.admit(gid, time.monotonic())
            if follow:
                handler(data)
        if follow and gid != before:
            self.commander_name = self._name(topic, gid)
            self.node.get_logger().info(f'commander: {self.commander_name} ({topic})')
        elif first_refusal:
            self.node.get_logger().warning(
                f'{topic} from {self._name(topic, gid)} refused: {self.commander_name} '
                'commands this rig (one commander; the enable or reset service hands over)')

    def _name(self, topic: str, gid: bytes) -> str:
        return publishers_by_gid(self.node, topic).get(gid, f'a publisher with GID {gid.hex()}')

    def hand_over(self) -> None:
        """The next publisher to send becomes the commander (the enable or reset service)."""
        with self.lock:
            self.gate.hand_over()

    def recent(self, within_s: float) -> bool:
        """Whether the commander sent within ``within_s`` (s)."""
        return self.gate.recent(time.monotonic(), within_s)

    def report(self) -> dict[str, object]:
        """Diagnostics values: the commander and the commands refused from others."""
        return {'commander': self.commander_name or '(none yet)',
                'commands_from_other_publishers': self.gate.refused_total,
                'commander_handovers': self.gate.handovers}

    def stop(self) -> None:
        """Stop reading (before the node is destroyed)."""
        self.reader.stop()
