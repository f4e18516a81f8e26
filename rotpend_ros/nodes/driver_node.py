"""driver_node: a rig's encoders and amplifier over serial or CAN, as joint_states/motor_command.

Lifecycle: configure opens the link, calibrates (arm 0, pendulums hanging pi) and starts the
I/O thread, disarmed, so the device hears a keep-alive in every state from configure to cleanup;
activate publishes joint_states and accepts motor_command, enable and clear_fault; deactivate
disarms (zero output) and stops publishing; cleanup stops the thread and closes the link.
``driver.autostart`` (default true) does configure + activate at start.

``driver.control: in_loop`` (with ``driver.io: process``): the rig process runs the controller
of the ``controller`` and ``swing_up`` sections (declared here then) on each sample; this node
serves the controller's ``enable``, publishes the law's motor_command and controller/mode as
telemetry, forwards parameter changes of those sections and refuses others' commands.
"""
from __future__ import annotations

import gc
import os
import signal
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger

from rotpend_ros.core.topics import CONTROLLER_MODE, HARDWARE_STATE, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.messages.cdr import encode_float64, float64_or_nan, JointStateEncoder
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.lqr import LqrDesignError
from rotpend_ros.core.host.driver import DriverSample
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.host.driver_loop import DriverLoop, set_realtime
from rotpend_ros.ros.rig_face import rig_face
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.stats import LateShare
from rotpend_ros.core.link.transport import TransportError
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, LATCHED_QOS, SENSOR_QOS, STATE_PUB_QOS
from rotpend_ros.ros.diagnostics import diagnostic, hardware_id, rig_text
from rotpend_ros.ros.commander import CommanderInputs, InLoopRefusals
from rotpend_ros.ros.log import log_crossing, CommandWarnings, Throttle
from rotpend_ros.ros.parameters import declare_config
from rotpend_ros.ros.runtime import run

SECTIONS = ('plant', 'actuator', 'timing', 'sensing', 'driver', 'io')
#: declared too with driver.control in_loop: the law's (controller_node's own sections)
LAW_SECTIONS = ('controller', 'swing_up')


def sections_of(cfg: RigConfig) -> tuple[str, ...]:
    """The parameter sections driver_node declares for ``cfg``."""
    return SECTIONS + (LAW_SECTIONS if cfg.values['driver.control'] == 'in_loop' else ())


class DriverNode(LifecycleNode):
    """Publishes joint_states per device sample; forwards motor_command as set-points."""

    def __init__(self) -> None:
        super().__init__('driver_node')
        self.cfg = declare_config(self, sections_of)
        self.params: DriverParams = self.cfg.section(DriverParams, 'driver')
        self.in_loop = self.params.control == 'in_loop'
        self.names = list(self.cfg.plant().joint_names)
        self.link_spec = LinkSpec.from_params(self.params, len(self.names))
        self.cfg.driver_core()  # ConfigError now, not at configure
        self.inputs = self.cfg.command_inputs()
        self.loop: DriverLoop | None = None
        self.active = False
        self.start_error = ''
        self.retry_timer = None
        self.commands_inactive = 0
        self.late_share = LateShare()
        self.inactive_gate = Throttle()
        self.command_warnings = CommandWarnings()
        # Best effort, not STATE_PUB_QOS: the I/O thread publishes (holding the GIL), and with
        # a reliable writer the wire went silent for 1.0 s after a subscriber process was
        # SIGKILLed (2 of 2 runs of test_driver_hil's watchdog test; best effort: 48.7, 49.8 ms).
        # With driver.io process the I/O runs in the rig process and a blocked publish cannot
        # reach the wire: reliable keep-last, as simulator_node, for default-QoS subscribers.
        self.state_pub = self.create_publisher(
            JointState, JOINT_STATES, STATE_PUB_QOS if self.params.io == 'process' else SENSOR_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.hardware_pub = self.create_publisher(String, HARDWARE_STATE, LATCHED_QOS)
        self.hardware_state = ''
        self.hardware_lock = threading.Lock()
        self.state_cdr = JointStateEncoder(self.names)
        if self.in_loop:
            self.start_law_face()
        else:
            # Off the executor, each command with its publisher (one commander): a command
            # goes to the device from the reader thread the moment it arrives.
            self.commands = CommanderInputs(self, self.inputs.params.joint_commands_topic,
                                            self.inputs.params.command_input,
                                            self.inputs.params.commander_hold_s,
                                            self.on_command, self.on_joint_commands)
        self.create_service(SetBool, '~/enable', self.on_enable)
        self.create_service(Trigger, '~/clear_fault', self.on_clear_fault)
        self.create_service(Trigger, '~/calibrate', self.on_calibrate)
        self.create_timer(1.0, self.publish_diagnostics,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        # A fault with no device frame (stale encoder, link lost) shows within 0.1 s too.
        self.create_timer(0.1, self.publish_hardware_state,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.publish_hardware_state()

    # --- the in-loop law's face (driver.control in_loop) -----------------------------------
    def start_law_face(self) -> None:
        """The controller's topics, its enable and its parameters, for the rig's law."""
        self.law_mode = ''
        self.law_pub = self.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        self.mode_pub = self.create_publisher(String, CONTROLLER_MODE, LATCHED_QOS)
        self.law_lock = threading.Lock()
        self.commands = InLoopRefusals(self, self.inputs.params.joint_commands_topic)
        self.create_service(SetBool, 'enable', self.on_law_enable)
        self.add_on_set_parameters_callback(self.on_set_parameters)

    def publish_law(self, volts: float, mode: str) -> None:
        """The law's set-point for a sample (motor_command, when active) and its mode
        (controller/mode, latched, when it changed), from the ring's record."""
        if self.active:
            try:
                self.law_pub.publish(encode_float64(volts))
            except RCLError:
                return  # the context is shutting down
        with self.law_lock:
            if mode == self.law_mode:
                return
            was, self.law_mode = self.law_mode, mode
        if was:
            log = self.get_logger().error if mode == 'fault' else self.get_logger().info
            log(f'in-loop law: mode {was} -> {mode}')
        try:
            self.mode_pub.publish(String(data=mode))
        except RCLError:
            pass

    def on_law_enable(self, request: SetBool.Request, response: SetBool.Response
                      ) -> SetBool.Response:
        """The controller's enable for the in-loop law: swing-up (clears its fault) or
        idle."""
        loop = self.loop
        if loop is None:
            response.success, response.message = False, 'driver not configured'
        else:
            response.success, response.message = loop.law_enable(request.data)
        self._log_service('in-loop law ' + ('enable' if request.data else 'disable'), response)
        return response

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Changes of the law's sections: the controller rebuilt and validated here, then
        given to the rig's law (its running state kept); refused with the reason otherwise."""
        from rotpend_ros.core.node_forms import node_controller  # in_loop only
        changes = {p.name: (list(p.value) if p.type_ == Parameter.Type.DOUBLE_ARRAY
                            else p.value) for p in params}
        if not any(name.split('.')[0] in LAW_SECTIONS for name in changes):
            return SetParametersResult(successful=True)
        values = dict(self.cfg.values)
        values.update(changes)
        try:
            cfg = RigConfig(values)
            controller = node_controller(cfg)
        except (ConfigError, LqrDesignError) as err:
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        loop = self.loop
        if loop is not None:
            ok, text = loop.retune(controller)
            if not ok:
                self.get_logger().warning(f'parameter change refused by the rig process: {text}')
                return SetParametersResult(successful=False, reason=text)
        self.cfg = cfg  # and the next configure builds the law from it
        self.get_logger().info('in-loop law parameters set: ' + ', '.join(
            f'{name} = {value!r}' for name, value in changes.items()))
        return SetParametersResult(successful=True)

    def describe(self) -> str:
        """Start-up text: rig, rate, transport, lifecycle state."""
        p, link = self.params, self.link_spec
        if link.kind == 'serial':
            transport = f'transport serial {link.port or "(driver.port not set)"} at {p.baud} baud'
        else:
            rate = f'{p.can_bitrate} bit/s' if p.can_bitrate else 'the interface bit rate'
            transport = f'transport can {link.name} at {rate}'
        state = ('active, disarmed (call ~/enable)' if self.active else
                 'unconfigured (driver.autostart false: ros2 lifecycle set '
                 f'{self.get_fully_qualified_name()} configure, then activate)')
        return f'{rig_text(self, self.cfg)}, {transport}, {state}'

    def publish_hardware_state(self) -> None:
        """hardware/state (latched) when it changed: armed, disarmed, fault, inactive or
        unconfigured (controller_node goes idle when it leaves armed)."""
        loop = self.loop
        state = ('unconfigured' if loop is None else
                 loop.core.state if self.active else 'inactive')
        with self.hardware_lock:
            if state == self.hardware_state:
                return
            self.hardware_state = state
            try:
                self.hardware_pub.publish(String(data=state))
            except RCLError:
                pass  # the context is shutting down

    # --- lifecycle -----------------------------------------------------------------------
    def autostart(self) -> DriverNode:
        """configure + activate when driver.autostart; a failed configure is tried again every
        driver.configure_retry_s (the node stays up, unconfigured, meanwhile)."""
        if self.params.autostart:
            self._autostart_attempt()
        return self

    def _autostart_attempt(self) -> None:
        if self.lifecycle_state() != 'unconfigured':  # configured by hand meanwhile
            self._stop_retrying()
            return
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self._stop_retrying()
            self.trigger_activate()
            return
        retry = self.params.configure_retry_s
        if retry <= 0.0:
            self.get_logger().error('autostart: configure failed; not retried '
                                    '(driver.configure_retry_s 0): configure by hand')
            return
        if self.retry_timer is None:
            self.retry_timer = self.create_timer(
                retry, self._autostart_attempt, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().error(f'autostart: trying configure again in {retry:g} s '
                                '(driver.configure_retry_s)')

    def _stop_retrying(self) -> None:
        if self.retry_timer is not None:
            self.destroy_timer(self.retry_timer)
            self.retry_timer = None

    def lifecycle_state(self) -> str:
        """The lifecycle state's label: unconfigured, inactive, active, finalized..."""
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the link, calibrate on the first device frame, start the I/O thread."""
        seq_bits = 16 if self.link_spec.kind == 'serial' else 8
        core = self.cfg.driver_core(seq_bits)
        if self.params.io == 'process':  # driver.io: the link in a rig process (core/rig)
            loop = rig_face(self)
            core = loop.core
        else:
            loop = DriverLoop(core, self.link_spec.open, self.cfg.dt, self.publish_sample,
                              warn=self.get_logger().warning, error=self.get_logger().error)
        try:
            loop.connect(self.params.connect_timeout)
        except TransportError as err:
            self.start_error = str(err)
            self.get_logger().error(f'configure failed, still unconfigured: cannot start the '
                                    f'link {self.link_spec.name!r}: {err}')
            return TransitionCallbackReturn.FAILURE
        self.loop = loop
        loop.start(self.params.rt_priority, self.params.lock_memory)
        if self.params.rt_priority > 1:
            # The executor thread too (it runs here): a preempted GIL holder delays the I/O.
            problem = set_realtime(self.params.rt_priority - 1)
            if problem:
                self.get_logger().warning(problem)
        sample = core.last_sample
        where = ', '.join(f'{name} {pos:.4f} rad' for name, pos in
                          zip(self.names, sample.position)) if sample is not None else ''
        io = 'rig process' if self.params.io == 'process' else 'I/O thread'
        self.get_logger().info(f'configured: calibrated on {self.link_spec.name} ({where}), '
                               f'{io} running, disarmed')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish samples and accept commands (disarmed: call enable)."""
        self.active = True
        self.get_logger().info('active: publishing joint_states, accepting motor_command; '
                               'disarmed until ~/enable')
        self.publish_hardware_state()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disarm (zero output) and stop publishing; the keep-alive goes on."""
        self.active = False
        self.loop.zero()
        self.get_logger().info('inactive: disarmed, output zero, keep-alive goes on')
        self.publish_hardware_state()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the I/O thread and close the link."""
        self.loop.close()
        self.loop = None
        self.get_logger().info(f'unconfigured: I/O stopped, {self.link_spec.name} closed')
        self.publish_hardware_state()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero output and close."""
        self.safe_stop()
        return TransitionCallbackReturn.SUCCESS

    # --- topics and services ---------------------------------------------------------------
    def _active(self) -> DriverLoop | None:
        loop = self.loop
        return loop if self.active and loop is not None and loop.running else None

    def on_command(self, data: bytes) -> None:
        """motor_command volts (serialised), when it is the active input (io.command_input);
        bytes that are no Float64 count as a refused NaN."""
        volts = float64_or_nan(data)
        self.forward(self.inputs.motor_command(volts), 'motor_command', volts)

    def on_joint_commands(self, data: bytes) -> None:
        """ros2_control's JointState command: the arm effort as volts, when active."""
        loop = self.loop
        volts = self.inputs.serialised_joint_command(
            data, loop.arm_rate() if loop is not None else 0.0)
        self.forward(volts, 'joint_commands (arm effort, in volts)', volts)

    def forward(self, volts: float | None, source: str, received: float | None) -> None:
        """Forward the command (validated and clamped by the core) to the device; None (a
        refused input) has no effect."""
        for text in self.inputs.take_warnings(time.monotonic()):
            self.get_logger().warning(text)
        if volts is None:
            return
        loop = self._active()
        if loop is None:
            self.commands_inactive += 1
            if self.inactive_gate():
                self.get_logger().warning(
                    f'{source} ignored: driver not active ({self.commands_inactive} so '
                    'far)')
            return
        accepted = loop.command(volts)
        counters = loop.core.counters
        self.command_warnings.report(self, source, received, volts, accepted,
                                     counters.commands_rejected, counters.commands_clamped,
                                     'output 0 V')

    def publish_sample(self, sample: DriverSample) -> None:
        """joint_states of one device sample, stamped with its arrival instant."""
        if not self.active:
            return
        age_ns = int((time.monotonic() - sample.host_t) * 1e9)
        sec, nanosec = divmod(self.get_clock().now().nanoseconds - age_ns, 1_000_000_000)
        msg = self.state_cdr.encode(sec, nanosec, sample.position, sample.velocity,
                                    sample.effort)
        try:
            self.state_pub.publish(msg)
        except RCLError:
            pass  # the context is shutting down; the I/O thread is being stopped
        if self.loop is not None and self.loop.core.state != self.hardware_state:
            self.publish_hardware_state()

    def on_enable(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        """Arm (refused while a fault is latched or when not active) or disarm."""
        loop = self._active()
        if loop is None:
            response.success, response.message = not request.data, 'driver not active'
        else:
            response.success, response.message = loop.enable(request.data)
            if response.success and request.data:
                self.commands.hand_over()  # the first publisher after enable commands
        self._log_service('enable' if request.data else 'disable', response)
        self.publish_hardware_state()
        return response

    def _log_service(self, name: str, response: SetBool.Response | Trigger.Response) -> None:
        """INFO for a service that did what it was asked, WARN for a refusal."""
        if response.success:
            self.get_logger().info(f'{name}: {response.message}')
        else:
            self.get_logger().warning(f'{name} refused: {response.message}')

    def on_clear_fault(self, request: Trigger.Request, response: Trigger.Response
                       ) -> Trigger.Response:
        """Clear latched faults; the driver stays disarmed until enable."""
        loop = self._active()
        if loop is None:
            response.success, response.message = False, 'driver not active'
        else:
            response.success, response.message = loop.clear_fault()
        self._log_service('clear_fault', response)
        self.publish_hardware_state()
        return response

    def on_calibrate(self, request: Trigger.Request, response: Trigger.Response
                     ) -> Trigger.Response:
        """Recalibrate on the next device frame (rig at rest; refused while armed)."""
        loop = self.loop
        if loop is None:
            response.success, response.message = False, 'driver not configured'
        else:
            response.success, response.message = loop.calibrate()
        self._log_service('calibrate', response)
        return response

    def publish_diagnostics(self) -> None:
        """About 1 Hz: state, faults and every counter."""
        loop = self.loop
        if loop is None:
            values: dict[str, object] = {'state': 'unconfigured'}
            level = DiagnosticStatus.WARN
        else:
            values = loop.report()
            crossing = self.late_share.update(loop.stats.overruns,
                                              loop.core.counters.feedback_received,
                                              time.monotonic())
            if crossing:  # a share in diagnostics; the log only when it crosses the threshold
                log_crossing(self, crossing, self.late_share.text(
                    'device samples (the I/O loop overran its period)')
                    + f' (period {self.cfg.dt * 1e3:g} ms, the longest '
                    f'{loop.stats.late_max_s * 1e3:.1f} ms late)')
            level = (DiagnosticStatus.ERROR if values['state'] == 'fault' else
                     DiagnosticStatus.WARN if loop.rt_warnings or self.late_share.above else
                     DiagnosticStatus.OK)
            values['rt_warnings'] = '; '.join(loop.rt_warnings)
            values['late_fraction'] = round(self.late_share.fraction, 4)
        values['commands_while_inactive'] = self.commands_inactive
        values.update(self.inputs.report())
        values.update(self.commands.report())
        values['link'] = self.link_spec.name
        self.diag_pub.publish(diagnostic(self, level, str(values['state']), values,
                                         hardware_id(self, self.cfg)))

    def safe_stop(self) -> None:
        """Zero on the wire, stop the thread, close the link (every exit path)."""
        loop = self.loop
        if loop is not None:
            loop.close()
            counters = loop.core.counters
            try:
                self.get_logger().info(
                    f'stopped: output zero, {self.link_spec.name} closed ({counters.faults} '
                    f'faults, {counters.enables} enables, {counters.commands_received} '
                    'commands)')
            except Exception:  # noqa: BLE001  (logging already shut down: nothing to add)
                pass

    def destroy_node(self) -> None:
        """Stop the command reader before the node's handles go."""
        self.commands.stop()
        super().destroy_node()


def _zero_on_sigterm(node_box: list[DriverNode]) -> None:
    """Wait for SIGTERM (blocked in every thread), zero the output, then stop like Ctrl-C."""
    signal.sigwait({signal.SIGTERM})
    if node_box:
        node_box[0].safe_stop()
    os.kill(os.getpid(), signal.SIGINT)


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros driver_node)."""
    sys.setswitchinterval(0.0005)  # the I/O thread waits less for the GIL
    # Block SIGTERM before any thread exists, so only the watcher thread receives it.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    box: list[DriverNode] = []
    threading.Thread(target=_zero_on_sigterm, args=(box,), name='sigterm', daemon=True).start()

    def make() -> DriverNode:
        box.append(DriverNode())
        gc.collect()
        gc.freeze()  # before the I/O thread starts: see nodes/common.run
        try:
            return box[0].autostart()
        except ConfigError:
            box[0].destroy_node()
            raise
    return run(make, args, executor_kind=lambda node: node.params.executor)


if __name__ == '__main__':
    raise SystemExit(main())
