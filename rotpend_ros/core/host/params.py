"""driver_node's settings (section ``driver``): the link both ends share and what only the host
does."""
from __future__ import annotations

from dataclasses import dataclass, field

from rotpend_ros.core.schema import spec
from rotpend_ros.core.wire.params import check_length, WireParams


@dataclass(frozen=True)
class DriverParams(WireParams):
    """driver_node settings (section ``driver``): the link both ends share (wire/params.py)
    and what only the host does."""

    autostart: bool = field(default=True, metadata=spec(
        'configure and activate at start (no lifecycle manager needed)'))
    offsets: tuple[float, ...] = field(default=(), metadata=spec(
        'per channel angle added at calibration: arm reads offset, pendulums pi + offset '
        '(empty: zeros)', 'rad', -10.0, 10.0))
    watchdog_timeout: float = field(default=0.05, metadata=spec(
        'armed: no motor_command for this long -> zero output and fault', 's', 0.001, 10.0))
    stale_timeout: float = field(default=0.05, metadata=spec(
        'no device frame for this long -> zero output and fault', 's', 0.001, 10.0))
    arm_limit: float = field(default=15.0, metadata=spec(
        'arm angle magnitude beyond which the driver faults (latched)', 'rad', 0.01, 1000.0))
    heartbeat_period: float = field(default=0.02, metadata=spec(
        'longest silence toward the device, in every lifecycle state from configure to '
        'cleanup (a Command repeating the current state fills the gap)', 's', 0.001, 10.0))
    stall_command: float = field(default=0.5, metadata=spec(
        'stall protection: armed, a command of at least this fraction of the voltage limit '
        'held for stall_time while the arm counter moves at most stall_counts -> fault (a '
        'blocked arm or a frozen arm encoder; 0: off)', '', 0.0, 1.0))
    stall_time: float = field(default=0.3, metadata=spec(
        'stall protection: how long the large command may meet a still arm counter '
        '(device clock)', 's', 0.01, 10.0))
    stall_counts: int = field(default=2, metadata=spec(
        'stall protection: arm counter span within stall_time that still counts as still',
        'counts', 0, 1000))
    calibration_rest_s: float = field(default=0.25, metadata=spec(
        'calibration waits until no counter has moved for this long (device clock): a pendulum '
        'still swinging would give a wrong zero (0: the first frame)', 's', 0.0, 10.0))
    calibration_rest_counts: int = field(default=1, metadata=spec(
        'largest counter change within the rest window that still counts as at rest',
        'counts', 0, 1000))
    max_joint_speed: float = field(default=50.0, metadata=spec(
        'fastest any joint can turn: a Feedback gap in which a counter could move half its '
        'range at this speed makes the unwrapped angles untrustworthy (fault, recalibrate)',
        'rad/s', 0.1, 10000.0))
    connect_timeout: float = field(default=5.0, metadata=spec(
        'configure waits this long for the first device frame (calibration)', 's', 0.01, 600.0))
    configure_retry_s: float = field(default=2.0, metadata=spec(
        'autostart: a failed configure (no port, no device frame) is tried again after this '
        'long until it succeeds, saying why each time (0: try once)', 's', 0.0, 600.0))
    reconnect_period: float = field(default=0.25, metadata=spec(
        'link lost: interval between attempts to reopen it', 's', 0.01, 60.0))
    rt_priority: int = field(default=0, metadata=spec(
        'SCHED_FIFO priority of the I/O thread (0: normal scheduling)', '', 0, 99))
    lock_memory: bool = field(default=False, metadata=spec(
        'mlockall(MCL_CURRENT | MCL_FUTURE) at activate, where the OS permits'))
    io: str = field(default='thread', metadata=spec(
        'where the link and its safety rules run: thread (an I/O thread of driver_node) or '
        'process (a rig process without rclpy, SCHED_FIFO at rt_priority or 40, exchanging '
        'samples and commands with driver_node through shared memory: doc/hardware.md)',
        choices=('thread', 'process')))
    control: str = field(default='topic', metadata=spec(
        'who computes the set-points: topic (motor_command from controller_node over DDS) or '
        'in_loop (the rig process runs the configured controller section\'s law on each '
        'sample and sends its set-point in the same period; driver_node serves enable, '
        'publishes motor_command and controller/mode as telemetry and refuses other '
        'publishers\' commands; needs driver.io process: doc/hardware.md)',
        choices=('topic', 'in_loop')))
    executor: str = field(default='events', metadata=spec(
        'rclpy executor of the node (the I/O has its own thread)',
        choices=('single_threaded', 'events')))

    def channel_offsets(self, n: int) -> list[float]:
        """Per-channel calibration offset, rad."""
        offsets = list(self.offsets) or [0.0] * n
        check_length('driver.offsets', offsets, n)
        return offsets
