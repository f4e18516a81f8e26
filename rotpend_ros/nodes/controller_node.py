"""controller_node: swing-up / LQR switching on every joint_states sample."""
from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool

from rotpend_ros.core.topics import CONTROLLER_MODE, HARDWARE_STATE, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.messages.cdr import CdrError, encode_float64, JointStateDecoder
from rotpend_ros.core.control.lqr import LqrDesignError
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.node_forms import node_controller
from rotpend_ros.core.measure.joint_map import JointMap
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.stats import LateShare, percentile_ms
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, LATCHED_QOS, SENSOR_QOS
from rotpend_ros.ros.diagnostics import diagnostic, hardware_id, rig_text
from rotpend_ros.ros.log import log_crossing, LATE_PERIODS, Throttle
from rotpend_ros.ros.parameters import declare_config
from rotpend_ros.ros.runtime import run

SECTIONS = ('plant', 'actuator', 'timing', 'controller', 'swing_up')


class ControllerNode(Node):
    """Event-driven: one motor_command per joint_states message."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('controller_node', **node_options)
        self.cfg = declare_config(self, SECTIONS)
        self.core = node_controller(self.cfg)
        plan_error = getattr(self.core.swing_up, 'plan_error', '')
        if plan_error:
            self.get_logger().warning(
                f'no swing-up plan for this rig ({plan_error}): every swing-up uses the '
                'energy law; a longer swing_up.plan_duration or a higher plan_voltage may '
                'give one')
        self.joints = JointMap(self.cfg.plant().joint_names)
        self.samples = 0
        self.bad_samples = 0
        self.compute_times: deque[float] = deque(maxlen=20000)
        self.repeated_samples = 0
        self.last_stamp: tuple[int, int] | None = None
        self.late_samples = 0
        self.late_gap_max = self.late_gap_period_max = 0.0
        self.late_share = LateShare()
        self.refused_gate = Throttle()
        self.command_pub = self.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        self.mode_pub = self.create_publisher(String, CONTROLLER_MODE, LATCHED_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.decoder = JointStateDecoder()
        self.create_subscription(JointState, JOINT_STATES, self.on_state, SENSOR_QOS,
                                 raw=True)
        self.create_service(SetBool, 'enable', self.on_enable)
        self.hardware_state = ''
        self.create_subscription(String, HARDWARE_STATE, self.on_hardware_state, LATCHED_QOS)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(1.0, self.publish_diagnostics,
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.published_mode: Mode | None = None
        self.core.enable(self.cfg.controller().autostart)
        self.publish_mode()

    # --- the control loop --------------------------------------------------------------
    def on_state(self, data: bytes) -> None:
        """Compute and publish the command for this sample (serialised JointState in,
        serialised Float64 out: core/messages/cdr.py)."""
        start = time.perf_counter()
        try:
            msg = self.decoder.decode(data)
        except CdrError as err:
            self.refuse(str(err))
            return
        stamp = (msg.sec, msg.nanosec)
        if stamp == self.last_stamp:
            # The same sample again (a lockstep simulator re-publishes its first sample until
            # a controller answers): one command per sample, or lockstep would step twice.
            self.repeated_samples += 1
            return
        gap = 0.0 if self.last_stamp is None else (
            (stamp[0] - self.last_stamp[0]) + (stamp[1] - self.last_stamp[1]) * 1e-9)
        self.last_stamp = stamp
        x = self.joints.state(msg)
        if x is None:
            self.refuse(f'names {list(msg.name)} must be {list(self.joints.joint_names)} with '
                        'finite positions and velocities')
        else:
            self.samples += 1
            unseen = round(gap / self.cfg.dt) - 1  # samples a stall kept from us
            if unseen > 0:
                self.core.missed(unseen)
            self.command_pub.publish(encode_float64(self.core.update(x, self.cfg.dt)))
            self.compute_times.append(time.perf_counter() - start)
            if self.core.mode != self.published_mode:
                self.publish_mode()
        if gap > LATE_PERIODS * self.cfg.dt:  # a share in diagnostics, WARN over a threshold
            self.late_samples += 1
            self.late_gap_max = max(self.late_gap_max, gap)
            self.late_gap_period_max = max(self.late_gap_period_max, gap)

    def refuse(self, why: str) -> None:
        """A sample no command can come from (undecodable, wrong names, not finite): counted,
        0 V out, then a throttled warning saying why."""
        self.bad_samples += 1
        self.command_pub.publish(encode_float64(0.0))
        if self.refused_gate():
            self.get_logger().warning(f'joint_states sample refused ({why}): output 0 V '
                                      f'({self.bad_samples} refused so far)')

    def publish_mode(self) -> None:
        """controller/mode (latched); a change is logged (ERROR with the reason for a fault)."""
        old, new = self.published_mode, self.core.mode
        if old is not None and new != old:
            if new == Mode.FAULT:
                self.get_logger().error(f'mode {old.value} -> fault: {self.core.fault_reason}; '
                                        'output 0 V until enable')
            else:
                self.get_logger().info(f'mode {old.value} -> {new.value}')
        self.published_mode = new
        self.mode_pub.publish(String(data=new.value))

    def describe(self) -> str:
        """Start-up text: rig, rate, balance law (and how it was designed), mode."""
        note = getattr(self.core.balance, 'note', '')
        return (f'{rig_text(self, self.cfg)}, balance law {self.cfg.controller().balance_law}'
                + (f' ({note})' if note else '') + f', mode {self.core.mode.value}'
                + ('' if self.cfg.controller().autostart else ' (call enable)'))

    def on_hardware_state(self, msg: String) -> None:
        """The amplifier left 'armed' (a fault, a disable, a deactivate): idle, zero output;
        a swing-up starts again only after this node's own enable (DESIGN.md)."""
        was, self.hardware_state = self.hardware_state, msg.data
        active = self.core.mode in (Mode.SWING_UP, Mode.BALANCE)
        if was == 'armed' and msg.data != 'armed' and active:
            self.core.enable(False)
            self.get_logger().info(f'hardware {msg.data}: idle until enable')
            self.publish_mode()

    # --- services and parameters -----------------------------------------------------------
    def on_enable(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        """Enable (swing-up; clears a fault) or disable (idle, zero output)."""
        self.get_logger().info(f'{"enable" if request.data else "disable"} requested '
                               f'(mode {self.core.mode.value})')
        self.core.enable(request.data)
        self.publish_mode()
        response.success = True
        response.message = f'mode {self.core.mode.value}'
        return response

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Rebuild the controller with new gains; reject values the design cannot take."""
        # self.cfg holds the start values and every accepted change since (not the start
        # overrides again: they would undo an earlier change of a key the YAML sets).
        values = dict(self.cfg.values)
        changes = {p.name: (list(p.value) if p.type_ == Parameter.Type.DOUBLE_ARRAY
                            else p.value) for p in params}
        values.update(changes)
        try:
            cfg = type(self.cfg)(values)
            core = node_controller(cfg)
        except (ConfigError, LqrDesignError) as err:
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self.core.retune(core)  # new gains, same running state (delay compensation included)
        self.cfg = cfg
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{name} = {value!r}' for name, value in changes.items()))
        return SetParametersResult(successful=True)

    def publish_diagnostics(self) -> None:
        """About 1 Hz: mode, counters, loop timing, gains."""
        crossing = self.late_share.update(self.late_samples, self.samples, time.monotonic())
        if crossing:
            log_crossing(self, crossing, self.late_share.text('joint_states samples')
                         + f' (period {self.cfg.dt * 1e3:g} ms, the longest gap of the last '
                         f'second {self.late_gap_period_max * 1e3:.1f} ms)')
        self.late_gap_period_max = 0.0
        level = (DiagnosticStatus.ERROR if self.core.mode == Mode.FAULT else
                 DiagnosticStatus.WARN if self.late_share.above else DiagnosticStatus.OK)
        k = self.core.balance
        self.diag_pub.publish(diagnostic(self, level, self.core.mode.value, {
            'mode': self.core.mode.value,
            'fault_reason': self.core.fault_reason,
            'samples': self.samples,
            'bad_samples': self.bad_samples,
            'repeated_samples': self.repeated_samples,
            'late_samples': self.late_samples,
            'late_fraction': round(self.late_share.fraction, 4),
            'late_gap_max_ms': round(self.late_gap_max * 1e3, 2),
            'mode_changes': self.core.mode_changes,
            'compute_p50_ms': percentile_ms(self.compute_times, 50),
            'compute_p99_ms': percentile_ms(self.compute_times, 99),
            'lqr_gain': np.array2string(k.k_state, precision=4),
            'lqr_delay_gain': k.k_delay,
            'closed_loop_max_abs_eig': float(np.max(np.abs(k.closed_loop))),
            'sample_period_s': self.cfg.dt,
            'catch_deg': self.core.params.catch_deg,
            'pendulum_error_deg': (math.degrees(float(np.max(np.abs(
                self.core.pendulum_errors(self.joints.last))))) if self.joints.last is not None
                else float('nan')),
        }, hardware_id(self, self.cfg)))

    def safe_stop(self) -> None:
        """Last word on the bus is zero volts."""
        self.core.enable(False)
        try:
            self.command_pub.publish(Float64(data=0.0))
        except Exception:  # noqa: BLE001  (context may already be shut down)
            pass


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros controller_node)."""
    return run(ControllerNode, args,
               executor_kind=lambda node: node.cfg.controller().executor)


if __name__ == '__main__':
    raise SystemExit(main())
