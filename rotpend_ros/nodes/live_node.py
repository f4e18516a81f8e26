"""live_node: a running rig in Foxglove (app or web) over the Foxglove WebSocket protocol.

Subscribes to the rig's contract topics and serves them, its URDF and the joint transforms
with foxglove-sdk's server; no ROS desktop install is needed on either side.
"""
from __future__ import annotations

import time
from typing import Callable

import foxglove
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from foxglove.channels import FrameTransformsChannel
from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3
from foxglove.websocket import ServerListener
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from rotpend_ros.core.config import urdf_for
from rotpend_ros.core.live import LiveParams, RateGate, SampleGaps
from rotpend_ros.core.messages.cdr import CdrError, JointStateDecoder
from rotpend_ros.core.messages.msgdef import full_definition, header_stamp_ns
from rotpend_ros.core.model.kinematics import JointFrames
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.topics import CONTROLLER_MODE, DIAGNOSTICS, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, LATCHED_QOS
from rotpend_ros.ros.diagnostics import diagnostic, hardware_id, rig_text
from rotpend_ros.ros.parameters import declare_config
from rotpend_ros.ros.runtime import run

SECTIONS = ('plant', 'timing', 'live')
#: a viewer's subscriptions: best effort (never slows a publisher), 100 deep (0.2 s at 500 Hz)
#: so that a busy moment of this process costs no sample (a lost one is counted from the
#: stamps); depth 10 lost 1-3 % of the samples on 2 cores at a load average of 5-11
VIEW_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
#: the channels a viewer sees, named relative to the rig (one layout fits every namespace)
ROBOT_DESCRIPTION = '/robot_description'
TF = '/tf'


def channel_name(topic: str) -> str:
    """The Foxglove channel of a contract topic: ``/`` + its name in the rig's namespace."""
    return topic if topic.startswith('/') else '/' + topic


class _Subscriptions(ServerListener):
    """Which channels viewers subscribe to; a new subscriber of a latched channel (the URDF,
    the mode) gets its message at once.

    Called on the server's thread once the subscription is registered: a message logged from
    here reaches the new subscriber (and the channel's others again: harmless, rare).
    """

    def __init__(self, latched: dict[str, Callable[[], None]]) -> None:
        self.latched = latched
        self.viewers: dict[int, set[str]] = {}
        self.subscribes = 0

    def on_subscribe(self, client: foxglove.websocket.Client,
                     channel: foxglove.websocket.ChannelView) -> None:
        """A viewer subscribed: count it; send it the URDF or the current mode."""
        self.subscribes += 1
        self.viewers.setdefault(client.id, set()).add(channel.topic)
        send = self.latched.get(channel.topic)
        if send is not None:
            send()

    def on_unsubscribe(self, client: foxglove.websocket.Client,
                       channel: foxglove.websocket.ChannelView) -> None:
        """A viewer unsubscribed or left."""
        topics = self.viewers.get(client.id, set())
        topics.discard(channel.topic)
        if not topics:
            self.viewers.pop(client.id, None)


class LiveNode(Node):
    """Forwards the contract topics (serialised, as received) to Foxglove viewers."""

    def __init__(self) -> None:
        super().__init__('live_node')
        self.cfg = declare_config(self, SECTIONS)
        self.params: LiveParams = self.cfg.section(LiveParams, 'live')
        self.urdf = urdf_for(self.cfg)
        self.frames = JointFrames(self.urdf, self.cfg.plant().joint_names)
        self.gaps = SampleGaps(self.cfg.dt)
        self.tf_gate = RateGate(self.params.transform_rate_hz)
        self.decoder = JointStateDecoder()
        self.refused = 0
        self.counts = {'motor_command': 0, 'mode': 0, 'diagnostics': 0}
        self.last_mode: bytes | None = None
        self.fox = foxglove.Context()

        def channel(topic: str, type_name: str) -> foxglove.Channel:
            return foxglove.Channel(
                topic, message_encoding='cdr', context=self.fox,
                schema=foxglove.Schema(name=type_name, encoding='ros2msg',
                                       data=full_definition(type_name).encode()))
        self.state_ch = channel(channel_name(JOINT_STATES), 'sensor_msgs/msg/JointState')
        self.command_ch = channel(channel_name(MOTOR_COMMAND), 'std_msgs/msg/Float64')
        self.mode_ch = channel(channel_name(CONTROLLER_MODE), 'std_msgs/msg/String')
        self.diag_ch = channel(channel_name(DIAGNOSTICS), 'diagnostic_msgs/msg/DiagnosticArray')
        self.urdf_ch = channel(ROBOT_DESCRIPTION, 'std_msgs/msg/String')
        self.urdf_cdr = serialize_message(String(data=self.urdf))
        self.tf_ch = FrameTransformsChannel(TF, context=self.fox)
        self.listener = _Subscriptions({ROBOT_DESCRIPTION: self.send_urdf,
                                        self.mode_ch.topic: self.send_mode})
        try:
            self.server = foxglove.start_server(
                name=f'rotpend_ros live {hardware_id(self, self.cfg)}', host=self.params.host,
                port=self.params.port, server_listener=self.listener, context=self.fox,
                message_backlog_size=self.params.client_backlog)
        except (OSError, RuntimeError) as err:  # the SDK reports a busy port as RuntimeError
            raise ConfigError(f"parameter 'live.port': cannot listen on "
                              f'{self.params.host}:{self.params.port}: {err}') from None
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.create_subscription(JointState, JOINT_STATES, self.on_state, VIEW_QOS, raw=True)
        self.create_subscription(Float64, MOTOR_COMMAND, self.on_command, VIEW_QOS, raw=True)
        # controller/mode with the contract's QoS (reliable, transient local): the current mode
        # reaches a viewer started after the last change; it is published on a change only.
        self.create_subscription(String, CONTROLLER_MODE, self.on_mode, LATCHED_QOS, raw=True)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self.on_diagnostics, VIEW_QOS,
                                 raw=True)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.publish_diagnostics, clock=steady)

    def describe(self) -> str:
        """Start-up text: rig, the URL to open, the transform rate."""
        rate = self.params.transform_rate_hz
        pace = f'at most {rate:g} Hz' if rate else 'per sample'
        return (f'{rig_text(self, self.cfg)}, Foxglove WebSocket on ws://{self.url_host()}:'
                f'{self.server.port}, transforms {pace}, {len(self.frames.joints)} URDF joints')

    def url_host(self) -> str:
        """The host part of the URL (IPv6 in brackets)."""
        host = self.params.host
        return f'[{host}]' if ':' in host else host

    # --- forwarding (the bytes as received: the viewer decodes CDR with the ros2msg schema) ---
    def on_state(self, data: bytes) -> None:
        """joint_states to /joint_states, stamped with the sample time; /tf when due."""
        stamp = header_stamp_ns(data)
        if stamp is None:
            self.refused += 1
            return
        self.gaps.observe(stamp)
        self.state_ch.log(data, log_time=stamp)
        if self.tf_ch.has_sinks() and self.tf_gate(stamp):
            try:
                fields = self.decoder.decode(data)
            except CdrError:
                self.refused += 1
                return
            self.send_transforms(stamp, fields.position)

    def send_transforms(self, stamp_ns: int, positions: tuple[float, ...]) -> None:
        """One FrameTransform per URDF joint at the sample's stamp."""
        if len(positions) != len(self.frames.joint_names):
            self.refused += 1
            return
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        at = Timestamp(sec=sec, nsec=nsec)
        self.tf_ch.log(FrameTransforms(transforms=[
            FrameTransform(timestamp=at, parent_frame_id=t.parent, child_frame_id=t.child,
                           translation=Vector3(x=t.translation[0], y=t.translation[1],
                                               z=t.translation[2]),
                           rotation=Quaternion(x=t.rotation[0], y=t.rotation[1],
                                               z=t.rotation[2], w=t.rotation[3]))
            for t in self.frames.transforms(positions)]), log_time=stamp_ns)

    def on_command(self, data: bytes) -> None:
        """motor_command to /motor_command."""
        self.counts['motor_command'] += 1
        self.command_ch.log(data, log_time=time.time_ns())

    def on_mode(self, data: bytes) -> None:
        """controller/mode to /controller/mode (kept for a later viewer)."""
        self.counts['mode'] += 1
        self.last_mode = bytes(data)
        self.mode_ch.log(data, log_time=time.time_ns())

    def on_diagnostics(self, data: bytes) -> None:
        """/diagnostics of every node (this one's too) to /diagnostics."""
        self.counts['diagnostics'] += 1
        self.diag_ch.log(data, log_time=time.time_ns())

    def send_urdf(self) -> None:
        """The URDF to /robot_description (a viewer subscribed to it)."""
        self.urdf_ch.log(self.urdf_cdr, log_time=time.time_ns())

    def send_mode(self) -> None:
        """The last mode again (a viewer subscribed after it was published)."""
        mode = self.last_mode
        if mode is not None:
            self.mode_ch.log(mode, log_time=time.time_ns())

    def publish_diagnostics(self) -> None:
        """About 1 Hz: viewers, what was forwarded, lost, skipped and refused."""
        lost = self.gaps.lost
        level = DiagnosticStatus.WARN if lost or self.refused else DiagnosticStatus.OK
        self.diag_pub.publish(diagnostic(self, level, 'serving', {
            'url': f'ws://{self.url_host()}:{self.server.port}',
            'viewers': len(self.listener.viewers),
            'subscriptions_made': self.listener.subscribes,
            'joint_states_received': self.gaps.received,
            'joint_states_lost': lost,
            'joint_states_repeated': self.gaps.repeated,
            'refused': self.refused,
            'transforms_sent': self.tf_gate.passed,
            'transforms_skipped': self.tf_gate.skipped,
            'motor_commands_received': self.counts['motor_command'],
            'mode_messages': self.counts['mode'],
            'diagnostics_forwarded': self.counts['diagnostics'],
            'client_backlog': self.params.client_backlog,
        }, hardware_id(self, self.cfg)))

    def safe_stop(self) -> None:
        """Close the viewers' connections."""
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros live)."""
    return run(LiveNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
