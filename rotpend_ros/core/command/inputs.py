"""The amplifier's command inputs: motor_command volts, or ros2_control's JointState commands.

ros2_control hardware components are C++; the bridge for a Python driver is the topic-based
system interface (ros-controls' ``joint_state_topic_hardware_interface/JointStateTopicSystem``,
formerly PickNik's ``topic_based_ros2_control``).  Its ``write()`` publishes a
sensor_msgs/JointState on ``joint_commands_topic`` whose ``name`` lists *every* joint of the
``<ros2_control>`` block, in that order, and whose ``position`` / ``velocity`` / ``effort``
arrays hold one entry per joint that *has* such a command interface, in the same order (not
one per name).  With the arm the only joint with a command interface, ``effort``, a message
is ``name: [arm, pendulum]``, ``effort: [tau]``, ``position: []``, ``velocity: []``.

:class:`JointCommandConverter` accepts that packed form and the full form (one effort per
name, as ``ros2 topic pub`` or a Python script writes it), picks the arm joint by name, and
turns its effort (N m) into the amplifier command (V) through the rig's actuator model
(``Actuator.volts_for_torque``, the inverse of the torque the simulator applies).  Everything
else is refused with a reason and has no effect.  A NaN/inf arm effort is passed on as a NaN
command, which the receivers refuse as they refuse a NaN motor_command (zero output, counted).

:class:`CommandInputs` is the arbitration of ``io.command_input``: exactly one input drives
the amplifier; messages on the other one are refused and counted, with a throttled warning
that names the parameter to change.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from typing import Sequence

from rotpend_ros.core.messages.cdr import CdrError, decode_joint_state
from rotpend_ros.core.model.actuators import Actuator
from rotpend_ros.core.schema import ConfigError, spec

#: the inputs ``io.command_input`` chooses between
COMMAND_INPUTS = ('motor_command', 'joint_commands')
#: least time between two warnings of one kind (refused on the inactive input, malformed), s
WARN_PERIOD_S = 5.0
# A ROS 2 topic name: tokens of letters, digits and underscores (not starting with a digit),
# separated by '/', optionally absolute or private ('~/').  rclpy would raise at subscription
# time with a traceback; checking here gives the key's name in the error instead.
_TOPIC = re.compile(r'^(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


@dataclass(frozen=True)
class CommandInputParams:
    """Which topic drives the amplifier (section ``io``; simulator_node and driver_node)."""

    command_input: str = field(default='motor_command', metadata=spec(
        "the amplifier's input: 'motor_command' (std_msgs/Float64, V) or 'joint_commands' "
        '(sensor_msgs/JointState, arm effort in N m, from ros2_control\'s topic-based system); '
        'messages on the other input are refused (counted)', choices=COMMAND_INPUTS))
    joint_commands_topic: str = field(default='joint_commands', metadata=spec(
        "topic of the JointState commands (the topic-based system's joint_commands_topic; "
        'relative names resolve in the node namespace)'))
    commander_hold_s: float = field(default=0.5, metadata=spec(
        'one commander: the publisher followed gives way to the next one after this silence '
        '(the enable or reset service hands over at once); commands of any other publisher '
        'are refused and counted', unit='s', low=0.01, high=60.0))

    def __post_init__(self) -> None:
        if not _TOPIC.match(self.joint_commands_topic):
            raise ConfigError(f"parameter 'io.joint_commands_topic': "
                              f'{self.joint_commands_topic!r} is not a ROS topic name '
                              f"(letters, digits, '_' separated by '/', e.g. 'joint_commands')")


class JointCommandError(ValueError):
    """A JointState command that cannot be used; the message is the reason."""


class JointCommandConverter:
    """JointState command fields to the amplifier command in volts.

    Parameters
    ----------
    joint_names : sequence of str
        The rig's joints, arm first (``plant.joint_names``: the names joint_states carries).
    actuator : Actuator
        The rig's actuator model (volts to torque, as the simulator applies it).
    """

    def __init__(self, joint_names: Sequence[str], actuator: Actuator) -> None:
        self.joint_names = tuple(joint_names)
        self.arm = self.joint_names[0]
        self.actuator = actuator

    def arm_effort(self, names: Sequence[str], effort: Sequence[float],
                   position: Sequence[float] = (), velocity: Sequence[float] = ()) -> float:
        """The arm's effort (N m; may be NaN/inf) of a JointState command.

        Raises
        ------
        JointCommandError
            Unknown or repeated joint name, no arm joint, position or velocity commands, no
            effort, an effort count that is neither one per name nor one (the arm's), or a
            nonzero effort for a pendulum joint (it has no actuator).
        """
        names = tuple(names)
        unknown = [n for n in names if n not in self.joint_names]
        if unknown:
            raise JointCommandError(f'unknown joint {unknown[0]!r} (this rig has '
                                    f'{list(self.joint_names)})')
        if len(set(names)) != len(names):
            raise JointCommandError(f'a joint is named twice in {list(names)}')
        if self.arm not in names:
            raise JointCommandError(f'no {self.arm!r} in name {list(names)}: only the arm '
                                    f'joint is actuated')
        if len(position) or len(velocity):
            raise JointCommandError(
                f'position ({len(position)}) or velocity ({len(velocity)}) commands: only an '
                f'effort command interface on {self.arm!r} is supported')
        if len(effort) == len(names):
            for name, value in zip(names, effort):
                if name != self.arm and not (math.isnan(value) or value == 0.0):
                    raise JointCommandError(f'effort {value} N m for {name!r}: the pendulum '
                                            f'joints are not actuated (0 or NaN only)')
            return float(effort[names.index(self.arm)])
        if len(effort) == 1:
            # The topic-based system's packed form: one entry per joint that has an effort
            # command interface, and the arm is the only one.
            return float(effort[0])
        if not len(effort):
            raise JointCommandError(f'no effort: give {self.arm!r} an effort command '
                                    f'interface')
        raise JointCommandError(f'{len(effort)} efforts for {len(names)} names: give one per '
                                f'name, or one (the arm\'s, as the topic-based system sends it)')

    def to_volts(self, names: Sequence[str], effort: Sequence[float],
                 position: Sequence[float] = (), velocity: Sequence[float] = (),
                 arm_rate: float = 0.0) -> float:
        """Amplifier command (V, before the receiver's clamp) for a JointState command, at the
        measured arm rate ``arm_rate`` (rad/s: the back-EMF of a DC motor); NaN for a NaN/inf
        arm effort.  Raises JointCommandError as :meth:`arm_effort`."""
        torque = self.arm_effort(names, effort, position, velocity)
        if not math.isfinite(torque):
            return math.nan
        volts = self.actuator.volts_for_torque(torque, arm_rate)
        if not math.isfinite(volts):
            # A finite effort beyond the float range in volts is clamped by the receiver
            # like any large command, not refused as NaN/inf.
            volts = math.copysign(sys.float_info.max, volts)
        return volts


@dataclass
class InputCounters:
    """Counters of the command inputs, all in diagnostics."""

    joint_commands_received: int = 0
    joint_commands_accepted: int = 0
    joint_commands_malformed: int = 0
    commands_inactive_input: int = 0


class CommandInputs:
    """Arbitration between motor_command and JointState commands (``io.command_input``).

    Parameters
    ----------
    params : CommandInputParams
        The ``io`` section.
    converter : JointCommandConverter
        JointState commands to volts for this rig.
    """

    def __init__(self, params: CommandInputParams, converter: JointCommandConverter) -> None:
        self.params = params
        self.active = params.command_input
        self.converter = converter
        self.counters = InputCounters()
        self.last_refusal = ''
        self._warned_at: dict[str, float] = {}
        self._pending: dict[str, tuple[str, int]] = {}

    def motor_command(self, volts: float) -> float | None:
        """A motor_command (V): the volts to apply, None if refused."""
        if self.active != 'motor_command':
            self._inactive('motor_command')
            return None
        return volts

    def joint_command(self, names: Sequence[str], effort: Sequence[float],
                      position: Sequence[float] = (), velocity: Sequence[float] = (),
                      arm_rate: float = 0.0) -> float | None:
        """A JointState command's fields, at the measured arm rate ``arm_rate`` (rad/s): the
        volts to apply (NaN for a NaN/inf arm effort: refused downstream), None if refused."""
        self.counters.joint_commands_received += 1
        if self.active != 'joint_commands':
            self._inactive('joint_commands')
            return None
        try:
            volts = self.converter.to_volts(names, effort, position, velocity, arm_rate)
        except JointCommandError as err:
            self.counters.joint_commands_malformed += 1
            self._refuse('malformed', f'JointState command on {self.params.joint_commands_topic!r}'
                                      f' refused: {err}')
            return None
        self.counters.joint_commands_accepted += 1
        return volts

    def serialised_joint_command(self, data: bytes, arm_rate: float = 0.0) -> float | None:
        """:meth:`joint_command` of a serialised sensor_msgs/JointState; bytes that do not
        decode are counted as malformed and refused (None), with the decoder's reason."""
        try:
            msg = decode_joint_state(data)
        except CdrError as err:
            self.counters.joint_commands_received += 1
            self.counters.joint_commands_malformed += 1
            self._refuse('malformed', f'JointState command on '
                                      f'{self.params.joint_commands_topic!r} refused: {err}')
            return None
        return self.joint_command(msg.name, msg.effort, msg.position, msg.velocity, arm_rate)

    def take_warnings(self, now: float) -> list[str]:
        """Warnings due at ``now`` (s): at most one per kind per WARN_PERIOD_S, each with the
        number of refusals it stands for; the node logs them."""
        out = []
        for kind, (text, count) in list(self._pending.items()):
            last = self._warned_at.get(kind)
            if last is None or now - last >= WARN_PERIOD_S:
                self._warned_at[kind] = now
                del self._pending[kind]
                out.append(text if count == 1 else f'{text} ({count} refused since the last '
                                                   f'warning)')
        return out

    def report(self) -> dict[str, object]:
        """What diagnostics shows: the active input, counters, the latest refusal."""
        return {'command_input': self.active, **self.counters.__dict__,
                'command_input_refusal': self.last_refusal}

    def _inactive(self, topic: str) -> None:
        self.counters.commands_inactive_input += 1
        self._refuse('inactive', f'{topic} ignored: io.command_input is {self.active!r} (set '
                                 f'io.command_input to {topic!r} to use it)')

    def _refuse(self, kind: str, text: str) -> None:
        self.last_refusal = text
        count = self._pending.get(kind, ('', 0))[1] + 1
        self._pending[kind] = (text, count)
