"""What every node shares: parameters from the core schema, QoS, diagnostics, main().

/rosout conventions of the three nodes: INFO once at start-up (rig, rate, executor, transport
where there is one: :func:`run` logs the node's ``describe()``), on every controller mode change
and on enable / disable / reset / clear_fault; WARN, throttled to one per
:data:`WARN_THROTTLE_S` per kind (a :class:`Throttle` per call site), on refused or clamped
commands and late samples; ERROR on a fault, with its reason.  Nothing per sample at INFO.
"""
from __future__ import annotations

import array
import gc
import hashlib
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.schema import ConfigError, ParamSpec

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
DIAGNOSTICS_TOPIC = '/diagnostics'
#: controller/mode: reliable + transient local, so a late subscriber sees the current mode
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: a repeated warning (refused or clamped command, late sample) at most this often, s
WARN_THROTTLE_S = 2.0


class Throttle:
    """Throttled logging: True at most once per ``period_s``; one gate per kind of warning.

    Hand-written instead of rclpy's ``throttle_duration_sec`` filter, which inspects the
    caller's frame on every call, logged or not: 0.28 ms per suppressed call measured here, a
    seventh of a 2 ms sample period, paid on every late sample of an already overloaded loop.
    A gate costs one clock read; the logger is called only for the lines that are logged.
    """

    def __init__(self, period_s: float = WARN_THROTTLE_S) -> None:
        self.period_s = period_s
        self._next = -math.inf

    def __call__(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period_s
        return True


class CommandWarnings:
    """The throttled WARN of a receiver whose command was altered: NaN/inf refused (0 V) or
    clamped to the voltage limit; one gate per kind, shared by simulator and driver."""

    def __init__(self) -> None:
        self.refused, self.clamped = Throttle(), Throttle()

    def report(self, node: Node, source: str, received: float | None, volts: float,
               applied: float, rejected: int, clamped: int, zero: str) -> None:
        """Warn if ``applied`` differs from ``volts`` (after the command went out: a logged
        line costs ~0.3 ms); ``zero`` says what the refusal did, the counts are the totals."""
        if applied == volts:
            return
        if not math.isfinite(volts):
            if self.refused():
                node.get_logger().warning(f'{source} {received!r} refused: {zero} '
                                          f'({rejected} refused so far)')
        elif self.clamped():
            node.get_logger().warning(f'{source} {volts:g} V clamped to {applied:g} V '
                                      f'({clamped} clamped so far)')


#: a sample counts as late when it comes this many sample periods after the previous one
LATE_PERIODS = 1.5

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_DOUBLE_ARRAY}


def override_values(node: Node) -> dict[str, Any]:
    """The parameter overrides given to ``node`` (params files, -p), as plain values.

    rclpy keeps them in ``Node._parameter_overrides``; reading them lets the core schema
    reject unknown keys, which rclpy itself silently ignores.
    """
    out = {}
    for name, param in node._parameter_overrides.items():  # noqa: SLF001 (see docstring)
        value = param.value
        out[name] = list(value) if isinstance(value, (array.array, tuple)) else value
    return out


def descriptor(s: ParamSpec) -> ParameterDescriptor:
    """ROS descriptor with description, unit, range and read-only flag of a schema entry."""
    text = s.description + (f' [{s.unit}]' if s.unit else '')
    if s.choices:
        text += ' (' + ', '.join(s.choices) + ')'
    d = ParameterDescriptor(description=text, read_only=s.read_only,
                            type=_TYPES[type(s.default)])
    if isinstance(s.default, float) and (s.low is not None or s.high is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(s.low if s.low is not None else -1e300),
            to_value=float(s.high if s.high is not None else 1e300), step=0.0)]
    elif isinstance(s.default, int) and not isinstance(s.default, bool) and s.low is not None:
        d.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
    return d


def declare_config(node: Node, sections: Sequence[str]) -> RigConfig:
    """Validate all overrides against the schema and declare this node's sections.

    Raises
    ------
    ConfigError
        Unknown key or invalid value (the message names the key and the allowed range).
    """
    cfg = RigConfig(override_values(node))
    resolved = cfg.resolved_values()
    for s in cfg.specs:
        if s.name.split('.')[0] in sections:
            node.declare_parameter(s.name, resolved[s.name], descriptor(s), ignore_override=True)
    return cfg


def rig_text(node: Node, cfg: RigConfig) -> str:
    """The start-up description every node begins with: rig, hardware_id and sample rate."""
    return (f'{cfg.plant_type} rig (hardware_id {hardware_id(node, cfg)}), '
            f'{cfg.values["timing.sample_rate_hz"]:g} Hz')


def hardware_id(node: Node, cfg: RigConfig) -> str:
    """The rig a node serves: its plant type and namespace, e.g. ``furuta:/rig1``."""
    return f'{cfg.plant_type}:{node.get_namespace()}'


def diagnostic(node: Node, level: int, message: str, values: dict[str, Any],
               rig: str = '') -> DiagnosticArray:
    """One-status DiagnosticArray named after the node (fully qualified), for rig ``rig``."""
    status = DiagnosticStatus(level=level, name=node.get_fully_qualified_name(),
                              message=message, hardware_id=rig or node.get_name())
    status.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [status]
    return msg


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def make_executor(kind: str) -> Any:
    """EventsExecutor (default: lowest latency here) or the single-threaded executor."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


class StopRequest:
    """SIGINT/SIGTERM as a flag the spin loop polls.

    rclpy's own handlers shut the context down from a signal, which deadlocks the rclpy 7.1
    EventsExecutor (its wake() waits on the spinning thread); polling a flag between
    ``spin_once`` calls stops both executors promptly and lets ``safe_stop`` run.
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signal = signum

    @property
    def requested(self) -> bool:
        """True once a stop signal arrived."""
        return self.signal is not None


def spin_until_stopped(executor: Any, node: Node, stop: StopRequest) -> None:
    """Spin until a stop signal arrives or the context shuts down."""
    while not stop.requested and node.context.ok():
        executor.spin_once(timeout_sec=0.1)


#: Fast DDS participant profile: UDP on 127.0.0.1 only, discovery by unicast to the local
#: ports (what rmw_fastrtps's LOCALHOST range sets up, without its shared-memory transport).
LOOPBACK_UDP_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rotpend_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rotpend_loopback_udp" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>rotpend_loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def _loopback_profile_file() -> Path:
    """LOOPBACK_UDP_PROFILE as a file (written once per content, atomically)."""
    digest = hashlib.sha256(LOOPBACK_UDP_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f'rotpend_ros_fastdds_loopback_udp_{digest}.xml'
    if not path.exists():
        partial = path.with_suffix(f'.{os.getpid()}.tmp')
        partial.write_text(LOOPBACK_UDP_PROFILE, encoding='utf-8')
        os.replace(partial, path)
    return path


def default_to_udp() -> None:
    """Fast DDS over UDP on loopback unless the user chose (``FASTDDS_BUILTIN_TRANSPORTS``).

    rclpy calls rcl_publish holding the GIL, and Fast DDS's shared-memory transport blocks a
    publish for its 1 s port health check when a peer process has died or hangs: driver_node's
    I/O thread sat 1.0 s in joint_states' publish (a stack dump on a 0.3 s stall) in 3 of 40
    controller SIGKILL/SIGSTOP injections, and in CI controller_node's motor_command stopped
    for exactly 1.000 s after the excite processes exited.  Every node of the loop therefore
    talks UDP (all peers still reach it); the bench's bare-rclpy baseline does the same, so
    its ratios compare like with like.

    ``FASTDDS_BUILTIN_TRANSPORTS`` alone is not enough with ``ROS_AUTOMATIC_DISCOVERY_RANGE=
    LOCALHOST`` (what the tools and tests use): rmw_fastrtps then replaces the built-in
    transports with its own shared memory + UDP.  So that range becomes the same localhost-only
    set-up from :data:`LOOPBACK_UDP_PROFILE` (range SYSTEM_DEFAULT, so rmw takes the profile
    as it is), unless the user gave a profile file or static peers.  Measured: the same 40
    injections, 0 late, the longest I/O stall 19 ms.  Call before ``rclpy.init``.
    """
    os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    env = os.environ
    if (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
            and env.get('FASTDDS_BUILTIN_TRANSPORTS') == 'UDPv4'
            and env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') == 'rmw_fastrtps_cpp'
            and not env.get('FASTRTPS_DEFAULT_PROFILES_FILE')
            and not env.get('FASTDDS_DEFAULT_PROFILES_FILE')
            and not env.get('ROS_STATIC_PEERS')):
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(_loopback_profile_file())
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'


def run(make_node: Callable[[], Node], args: Iterable[str] | None = None,
        executor_kind: Callable[[Node], str] = lambda node: 'events') -> int:
    """Jazzy main(): init, spin, clean shutdown; exit code 1 on invalid configuration.

    The node's ``safe_stop()`` (zero output) runs on every exit path, and the process then
    ends without the interpreter's teardown (:func:`exit_without_teardown`).
    """
    default_to_udp()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    node = None
    executor = None
    code = 0
    try:
        # Start-up leaves ~130k objects (numpy, scipy, rclpy, imported by now); a full
        # collection walking them pauses every thread for ~60 ms under load, longer than a
        # command watchdog. Freeze them into the permanent generation: later collections only
        # see new objects. Before the node exists: the controller publishes its latched mode
        # in __init__, and a harness that arms the driver on it must not wait out a collection
        # before the first command. What the node's construction adds is frozen too (freeze
        # alone is cheap; the collection is what costs).
        gc.collect()
        gc.freeze()
        node = make_node()
        gc.freeze()
        kind = executor_kind(node)
        executor = make_executor(kind)
        describe = getattr(node, 'describe', None)
        node.get_logger().info(f'started: {describe() + ", " if describe else ""}'
                               f'{kind} executor')
        executor.add_node(node)
        spin_until_stopped(executor, node, stop)
    except ConfigError as err:
        print(f'[{sys.argv[0]}] invalid parameters: {err}', file=sys.stderr, flush=True)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            safe_stop = getattr(node, 'safe_stop', None)
            if safe_stop is not None:
                safe_stop()
            # Out of the executor before its handles go: destroying a node an EventsExecutor
            # still holds aborted driver_node once in ~20 shutdowns (malloc_consolidate).
            if executor is not None:
                executor.remove_node(node)
                executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    exit_without_teardown(code)
    return code  # not reached


def exit_without_teardown(code: int) -> None:
    """End the process with ``code`` once the node is stopped and destroyed, skipping the
    interpreter's finalisation and the C++ static destructors after it.

    The output is zero, the link closed and the DDS entities destroyed (peers have seen the
    node leave) before this; what is skipped is only the freeing of memory the OS reclaims
    anyway. That teardown of rclpy's and Fast DDS's objects aborted driver_node in the soak
    (``malloc_consolidate(): unaligned fastbin chunk``, exit -6, after faulthandler had been
    finalised: past the Python code), turning a clean stop into a crash report.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed or broken pipe: nothing left to say there
    os._exit(code)
