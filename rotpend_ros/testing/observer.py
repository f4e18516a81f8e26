"""The one observer node for demos, tests and benchmarks: records the contract topics of one
rig or several (each a namespace), calls the services.

It runs in its own rclpy Context and spins in a background thread, so a test or tool can wait
on conditions (never on sleeps) while the nodes under test run in other processes.  Service
calls await their future (a done callback sets an event), they do not poll it.  A benchmark
asks for deep best-effort queues (``depth``), the EventsExecutor and the diagnostics history,
so that it loses no sample that reached it on a busy machine and can read the nodes' own
counters over a window.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger

from rotpend_ros.core.topics import CONTROLLER_MODE, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.messages.cdr import CdrError, float64_or_nan, JointStateDecoder
from rotpend_ros.core.wrapping import wrap_deg
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, LATCHED_QOS, SENSOR_QOS

#: driver_node's private services (README: the controller's enable shares the namespace)
DRIVER_SERVICES = ('driver_node/enable', 'driver_node/clear_fault')


@dataclass
class Recording:
    """Everything seen of one rig, with receive times (time.monotonic, s); the diagnostics
    (the absolute /diagnostics: every rig's) are kept in the first namespace's."""

    state_t: list[float] = field(default_factory=list)      # header stamps, s
    state_rx: list[float] = field(default_factory=list)
    position: list[list[float]] = field(default_factory=list)
    velocity: list[list[float]] = field(default_factory=list)
    mode_at_state: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    command_rx: list[float] = field(default_factory=list)
    command: list[float] = field(default_factory=list)
    mode: str = ''                                          # the latest controller/mode
    modes: list[tuple[float, str]] = field(default_factory=list)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    diagnostics_rx: dict[str, float] = field(default_factory=dict)  # name -> receive time
    #: (receive time, status name, values) of every status, with ``diagnostics_history``
    diagnostics_history: list[tuple[float, str, dict[str, str]]] = field(default_factory=list)


def _topic(namespace: str, name: str) -> str:
    """``name`` in ``namespace`` as an absolute topic name."""
    return f'{namespace.rstrip("/")}/{name}'


class Recorder:
    """Subscribes joint_states, motor_command and controller/mode of each namespace, and the
    diagnostics.

    Parameters
    ----------
    namespaces : str or sequence of str
        The rig's namespace, or several rigs' (``/rig0``, ``/rig1`` ...): the first is the
        observer node's own, where its service calls go; :attr:`data` is its recording and
        :attr:`recordings` holds every one.
    domain_id : int or None
        ROS_DOMAIN_ID of the observer (None: the environment's).
    depth : int
        Queue depth of the best-effort samples and commands subscriptions (1: the loop's own
        QoS; a benchmark takes 1000 so that a busy observer loses nothing that reached it).
    executor : str
        'single_threaded' or 'events' (the EventsExecutor: a benchmark's receive times).
    diagnostics_history : bool
        Also keep every diagnostics status received (:attr:`Recording.diagnostics_history`),
        not only the latest of each node.
    """

    def __init__(self, namespaces: str | Sequence[str] = '/', domain_id: int | None = None,
                 depth: int = 1, executor: str = 'single_threaded',
                 diagnostics_history: bool = False) -> None:
        self.namespaces = [namespaces] if isinstance(namespaces, str) else list(namespaces)
        if not self.namespaces:
            raise ValueError('Recorder: namespaces is empty; give at least one')
        if executor not in ('single_threaded', 'events'):
            raise ValueError(f'Recorder: executor {executor!r}: use single_threaded or events')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('rotpend_recorder', namespace=self.namespaces[0], context=self.context)
        self.lock = threading.RLock()
        self._history = diagnostics_history
        self.recordings = {ns: Recording() for ns in self.namespaces}
        # Clients are made once and kept: discovery of a new client can stall other processes.
        self._clients: dict[str, Any] = {}
        self._joint_cmd_pubs: dict[str, Any] = {}
        samples = SENSOR_QOS if depth == 1 else QoSProfile(
            depth=depth, reliability=SENSOR_QOS.reliability, durability=SENSOR_QOS.durability,
            history=SENSOR_QOS.history)
        n = self.node
        self.undecodable = 0
        for ns in self.namespaces:
            # The two sample-rate topics as bytes, decoded by core/messages/cdr (what the
            # nodes do): the observer shares its process and CPU with the caller.
            decoder = JointStateDecoder()
            n.create_subscription(JointState, _topic(ns, JOINT_STATES),
                                  lambda b, ns=ns, d=decoder: self._on_state(ns, d, b),
                                  samples, raw=True)
            n.create_subscription(Float64, _topic(ns, MOTOR_COMMAND),
                                  lambda b, ns=ns: self._on_command(ns, b), samples, raw=True)
            n.create_subscription(String, _topic(ns, CONTROLLER_MODE),
                                  lambda m, ns=ns: self._on_mode(ns, m), LATCHED_QOS)
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, 50)
        if executor == 'events':
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    @property
    def data(self) -> Recording:
        """The first namespace's recording (the observer's own rig)."""
        return self.recordings[self.namespaces[0]]

    @property
    def mode(self) -> str:
        """The first namespace's latest controller/mode ('' before one arrived)."""
        return self.data.mode

    def _spin(self) -> None:
        while self.context.ok() and not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except (rclpy.executors.ExternalShutdownException, KeyboardInterrupt):
                return

    # --- callbacks -----------------------------------------------------------------------
    def _on_state(self, namespace: str, decoder: JointStateDecoder, data: bytes) -> None:
        rx = time.monotonic()
        try:
            msg = decoder.decode(data)
        except CdrError:
            self.undecodable += 1
            return
        with self.lock:
            d = self.recordings[namespace]
            d.state_t.append(msg.sec + 1e-9 * msg.nanosec)
            d.state_rx.append(rx)
            d.position.append(list(msg.position))
            d.velocity.append(list(msg.velocity))
            d.mode_at_state.append(d.mode)
            d.names = list(msg.name)

    def _on_command(self, namespace: str, data: bytes) -> None:
        rx, volts = time.monotonic(), float64_or_nan(data)  # NaN: what the publisher sent
        with self.lock:
            d = self.recordings[namespace]
            d.command_rx.append(rx)
            d.command.append(volts)

    def _on_mode(self, namespace: str, msg: String) -> None:
        with self.lock:
            d = self.recordings[namespace]
            d.mode = msg.data
            d.modes.append((time.monotonic(), msg.data))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        with self.lock:
            d = self.data
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                d.diagnostics[status.name] = values
                d.diagnostics_rx[status.name] = now
                if self._history:
                    d.diagnostics_history.append((now, status.name, values))

    # --- helpers for callers -------------------------------------------------------------
    def wait_for(self, predicate: Callable[['Recorder'], bool], timeout: float,
                 what: str = 'condition') -> None:
        """Poll ``predicate`` until true; TimeoutError naming ``what`` otherwise."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate(self):
                    return
            time.sleep(0.01)
        raise TimeoutError(f'timed out after {timeout} s waiting for {what}')

    def wait_flowing(self, count: int, timeout_s: float) -> None:
        """Until every namespace has brought ``count`` more samples and commands than at the
        call; TimeoutError otherwise."""
        with self.lock:
            start = {ns: (len(d.state_rx), len(d.command_rx))
                     for ns, d in self.recordings.items()}
        self.wait_for(lambda r: all(
            len(d.state_rx) - start[ns][0] >= count and len(d.command_rx) - start[ns][1] >= count
            for ns, d in r.recordings.items()), timeout_s,
            f'{count} samples and commands of {", ".join(self.namespaces)}')

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service and await the response (TimeoutError naming the service)."""
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} not available')
        answered = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: answered.set())
        if not answered.wait(timeout):
            raise TimeoutError(f'service {name} did not answer')
        return future.result()

    def enable_controller(self, on: bool) -> Any:
        """controller_node's enable service."""
        return self.call(SetBool, 'enable', SetBool.Request(data=on))

    def reset_simulator(self) -> Any:
        """simulator_node's reset service."""
        return self.call(Trigger, 'reset', Trigger.Request())

    def enable_driver(self, on: bool = True) -> Any:
        """driver_node's enable service (arm or disarm the amplifier)."""
        return self.call(SetBool, DRIVER_SERVICES[0], SetBool.Request(data=on))

    def clear_fault(self) -> Any:
        """driver_node's clear_fault service."""
        return self.call(Trigger, DRIVER_SERVICES[1], Trigger.Request())

    def driver_diag(self) -> dict[str, str]:
        """driver_node's latest diagnostics."""
        return self.diagnostics_of('driver_node')

    def driver_diag_after(self, t: float) -> dict[str, str]:
        """driver_node's latest diagnostics if received after monotonic ``t`` (they come at
        1 Hz: an older one can predate a service call just made), else {}."""
        with self.lock:
            for name, values in self.data.diagnostics.items():
                if 'driver_node' in name and self.data.diagnostics_rx.get(name, -1.0) > t:
                    return dict(values)
        return {}

    def pendulum_wrapped_deg(self, since: float = 0.0) -> list[tuple[float, float]]:
        """(receive time, wrapped pendulum angle in degrees) of the states after ``since``."""
        with self.lock:
            d = self.data
            return [(t, float(wrap_deg(p[1]))) for t, p in zip(d.state_rx, d.position)
                    if t > since]

    def balanced_since(self, limit_deg: float = 2.0) -> float | None:
        """Receive time that began the current run of states with |wrapped pendulum| below
        ``limit_deg`` (None if the latest state is outside)."""
        with self.lock:
            d = self.data
            start = None
            for t, p in zip(reversed(d.state_rx), reversed(d.position)):
                if abs(float(wrap_deg(p[1]))) >= limit_deg:
                    break
                start = t
            return start

    def publish_command(self, volts: float) -> None:
        """Publish one motor_command (tests of bad input)."""
        if not hasattr(self, '_cmd_pub'):
            self._cmd_pub = self.node.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        self._cmd_pub.publish(Float64(data=volts))

    def publish_joint_command(self, names: list[str], effort: list[float],
                              topic: str = 'joint_commands') -> None:
        """Publish one JointState command as ros2_control's topic-based system does (QoS
        reliable, keep last 1; every joint named, efforts only for the actuated ones)."""
        if topic not in self._joint_cmd_pubs:
            self._joint_cmd_pubs[topic] = self.node.create_publisher(JointState, topic, 1)
        msg = JointState(name=list(names), effort=[float(v) for v in effort])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._joint_cmd_pubs[topic].publish(msg)

    def diagnostics_of(self, name_part: str) -> dict[str, str]:
        """Latest diagnostics key-values of the node whose status name contains ``name_part``."""
        with self.lock:
            for name, values in self.data.diagnostics.items():
                if name_part in name:
                    return dict(values)
        return {}

    def forget(self) -> None:
        """Drop everything seen so far (a test that starts its rig again)."""
        with self.lock:
            self.recordings = {ns: Recording() for ns in self.namespaces}

    def close(self) -> None:
        """Stop spinning and shut the context down."""
        # Join the spin thread first: spinning on a context being shut down raises in rcl.
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        for client in self._clients.values():
            self.node.destroy_client(client)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'Recorder':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
