"""The one observer node for demos and tests: records the contract topics, calls the services.

It runs in its own rclpy Context and spins in a background thread, so a test or tool can wait
on conditions (never on sleeps) while the nodes under test run in other processes.  Service
calls await their future (a done callback sets an event), they do not poll it.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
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
    """Everything seen, with receive times (time.monotonic, s)."""

    state_t: list[float] = field(default_factory=list)      # header stamps, s
    state_rx: list[float] = field(default_factory=list)
    position: list[list[float]] = field(default_factory=list)
    velocity: list[list[float]] = field(default_factory=list)
    mode_at_state: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    command_rx: list[float] = field(default_factory=list)
    command: list[float] = field(default_factory=list)
    modes: list[tuple[float, str]] = field(default_factory=list)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    diagnostics_rx: dict[str, float] = field(default_factory=dict)  # name -> receive time


class Recorder:
    """Subscribes joint_states, motor_command, controller/mode and diagnostics."""

    def __init__(self, namespace: str = '/', domain_id: int | None = None) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('rotpend_recorder', namespace=namespace, context=self.context)
        self.lock = threading.RLock()
        self.data = Recording()
        self.mode = ''
        # Clients are made once and kept: discovery of a new client can stall other processes.
        self._clients: dict[str, Any] = {}
        self._joint_cmd_pubs: dict[str, Any] = {}
        n = self.node
        # The two sample-rate topics as bytes, decoded by core/messages/cdr (what the nodes do):
        # the observer shares its process and CPU with the test that waits on it.
        self._states = JointStateDecoder()
        self.undecodable = 0
        n.create_subscription(JointState, JOINT_STATES, self._on_state, SENSOR_QOS, raw=True)
        n.create_subscription(Float64, MOTOR_COMMAND, self._on_command, SENSOR_QOS, raw=True)
        n.create_subscription(String, CONTROLLER_MODE, self._on_mode, LATCHED_QOS)
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, 50)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok() and not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except (rclpy.executors.ExternalShutdownException, KeyboardInterrupt):
                return

    # --- callbacks -----------------------------------------------------------------------
    def _on_state(self, data: bytes) -> None:
        rx = time.monotonic()
        try:
            msg = self._states.decode(data)
        except CdrError:
            self.undecodable += 1
            return
        with self.lock:
            d = self.data
            d.state_t.append(msg.sec + 1e-9 * msg.nanosec)
            d.state_rx.append(rx)
            d.position.append(list(msg.position))
            d.velocity.append(list(msg.velocity))
            d.mode_at_state.append(self.mode)
            d.names = list(msg.name)

    def _on_command(self, data: bytes) -> None:
        rx, volts = time.monotonic(), float64_or_nan(data)  # NaN: what the publisher sent
        with self.lock:
            self.data.command_rx.append(rx)
            self.data.command.append(volts)

    def _on_mode(self, msg: String) -> None:
        with self.lock:
            self.mode = msg.data
            self.data.modes.append((time.monotonic(), msg.data))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self.lock:
            for status in msg.status:
                self.data.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
                self.data.diagnostics_rx[status.name] = time.monotonic()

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
            self.data = Recording()
            self.mode = ''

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
