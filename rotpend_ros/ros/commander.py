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
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rotpend_ros.core.command.commander import CommanderGate
from rotpend_ros.core.topics import MOTOR_COMMAND
from rotpend_ros.ros.command_reader import Batch, CommandReader, publishers_by_gid
from rotpend_ros.ros.contract import SENSOR_QOS

#: a refused publisher's WARN waits this long for discovery to name its node, s
NAME_WAIT_S = 2.0
#: the receivers' command subscriptions: best effort as the loop's (SENSOR_QOS), but keeping
#: the last 8, so another publisher's message cannot overwrite the commander's before it is
#: taken (depth 1 keeps one message of all writers); each wake applies only the commander's
#: newest, so a backlog after a stall is never replayed
COMMAND_QOS = QoSProfile(depth=8, reliability=SENSOR_QOS.reliability,
                         durability=SENSOR_QOS.durability, history=SENSOR_QOS.history)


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
        self.warned: set[bytes] = set()
        self.first_refused: dict[bytes, float] = {}
        self.reader = CommandReader(node, [
            (Float64, MOTOR_COMMAND, COMMAND_QOS, self._reader_of(
                MOTOR_COMMAND, active_input == 'motor_command', on_motor_command)),
            (JointState, joint_commands_topic, COMMAND_QOS, self._reader_of(
                joint_commands_topic, active_input == 'joint_commands', on_joint_commands)),
        ]).start()

    def _reader_of(self, topic: str, active: bool, handler: Callable[[bytes], None]
                   ) -> Batch:
        if active:
            return lambda messages: self._take(topic, messages, handler)

        def inactive(messages: list[tuple[bytes, bytes]]) -> None:
            with self.lock:
                for data, _ in messages:
                    handler(data)  # refused and counted as the inactive input
        return inactive

    def _take(self, topic: str, messages: list[tuple[bytes, bytes]],
              handler: Callable[[bytes], None]) -> None:
        """The commander's newest message of this wake is applied (after a stall a backlog
        is never replayed); the others' are refused."""
        now = time.monotonic()
        newest, refused = None, []
        with self.lock:
            before = self.gate.commander
            for data, gid in messages:
                if self.gate.admit(gid, now)[0]:
                    newest = (data, gid)
                elif gid not in self.warned:
                    refused.append(gid)
            if newest is not None:
                handler(newest[0])
        if newest is not None and newest[1] != before:
            gid = newest[1]
            self.commander_name = self._name(topic, gid) or f'the publisher {gid.hex()}'
            self.node.get_logger().info(f'commander: {self.commander_name} ({topic})')
        for gid in dict.fromkeys(refused):
            self._warn_refused(topic, gid, now)

    def _warn_refused(self, topic: str, gid: bytes, now: float) -> None:
        # Once per publisher, with its node's name: discovery can report a writer before its
        # node's name, so the WARN waits for the name up to NAME_WAIT_S.
        first = self.first_refused.setdefault(gid, now)
        name = self._name(topic, gid)
        if not name and now - first < NAME_WAIT_S:
            return
        self.warned.add(gid)
        self.node.get_logger().warning(
            f'{topic} from {name or f"the publisher {gid.hex()}"} refused: '
            f'{self.commander_name} commands this rig (one commander; the enable or reset '
            'service hands over)')

    def _name(self, topic: str, gid: bytes) -> str:
        """The publisher's node name, '' while discovery does not know it yet."""
        name = publishers_by_gid(self.node, topic).get(gid, '')
        return '' if not name or '_UNKNOWN_' in name else name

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


class InLoopRefusals:
    """driver.control in_loop: the rig's in-loop law commands it, so every motor_command and
    joint_commands message but driver_node's own telemetry is refused, counted and (once per
    publisher, with its node's name) reported; the same interface as CommanderInputs.

    Parameters
    ----------
    node : rclpy.node.Node
        driver_node (its own motor_command publisher is the telemetry).
    joint_commands_topic : str
        io.joint_commands_topic.
    """

    def __init__(self, node: Node, joint_commands_topic: str) -> None:
        self.node = node
        self.lock = threading.Lock()
        self.own: set[bytes] = set()
        self.warned: set[bytes] = set()
        self.first_refused: dict[bytes, float] = {}
        self.refused = 0
        self.reader = CommandReader(node, [
            (Float64, MOTOR_COMMAND, COMMAND_QOS,
             lambda messages: self._take(MOTOR_COMMAND, messages)),
            (JointState, joint_commands_topic, COMMAND_QOS,
             lambda messages: self._take(joint_commands_topic, messages)),
        ]).start()

    def _take(self, topic: str, messages: list[tuple[bytes, bytes]]) -> None:
        now = time.monotonic()
        me = self.node.get_fully_qualified_name()
        for _, gid in messages:
            if gid in self.own:
                continue
            name = '' if gid in self.warned else publishers_by_gid(self.node, topic).get(gid, '')
            if name == me:
                self.own.add(gid)  # this node's telemetry (its publisher is local: known)
                continue
            with self.lock:
                self.refused += 1
            if gid in self.warned:
                continue
            first = self.first_refused.setdefault(gid, now)
            if (not name or '_UNKNOWN_' in name) and now - first < NAME_WAIT_S:
                continue
            self.warned.add(gid)
            self.node.get_logger().warning(
                f'{topic} from {name or f"the publisher {gid.hex()}"} refused: the in-loop law '
                'commands this rig (driver.control in_loop)')

    def hand_over(self) -> None:
        """Nothing to hand over: the in-loop law is the one commander."""

    def report(self) -> dict[str, object]:
        """Diagnostics values: the commander and the commands refused."""
        with self.lock:
            return {'commander': 'in-loop law (driver.control in_loop)',
                    'commands_from_other_publishers': self.refused, 'commander_handovers': 0}

    def stop(self) -> None:
        """Stop reading (before the node is destroyed)."""
        self.reader.stop()
