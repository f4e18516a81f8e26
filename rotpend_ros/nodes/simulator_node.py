"""simulator_node: the plant behind the driver's topics (hardware-in-the-loop over DDS)."""
from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from rotpend_ros.core.topics import CLOCK, HARDWARE_STATE, JOINT_STATES
from rotpend_ros.core.messages.cdr import float64_or_nan, JointStateEncoder
from rotpend_ros.core.node_forms import node_rig
from rotpend_ros.core.sim.lockstep import SimulatorLoop
from rotpend_ros.core.sim.simulation import Sample
from rotpend_ros.core.stats import LateShare, percentile_ms
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, LATCHED_QOS, STATE_PUB_QOS
from rotpend_ros.ros.diagnostics import diagnostic, hardware_id, rig_text
from rotpend_ros.ros.commander import CommanderInputs
from rotpend_ros.ros.log import log_crossing, CommandWarnings, Throttle
from rotpend_ros.ros.parameters import declare_config
from rotpend_ros.ros.runtime import run

SECTIONS = ('plant', 'actuator', 'timing', 'sensing', 'simulator', 'io')


class SimulatorNode(Node):
    """Publishes joint_states per sample; applies motor_command (real-time or lockstep)."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('simulator_node', **node_options)
        self.cfg = declare_config(self, SECTIONS)
        self.params = self.cfg.simulator()
        self.sim = self.cfg.plant_simulator(rig=node_rig(self.cfg))
        self.loop = SimulatorLoop(self.sim, self.params.lockstep, self.params.lockstep_timeout,
                                  self.params.realtime_factor)
        self.names = list(self.cfg.plant().joint_names)
        self.tick_period = self.cfg.dt / self.params.realtime_factor
        self.late_gate, self.command_warnings = Throttle(), CommandWarnings()
        self.late_share = LateShare()
        self.impulses = 0
        self.state_pub = self.create_publisher(JointState, JOINT_STATES, STATE_PUB_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.inputs = self.cfg.command_inputs()
        self.state_cdr = JointStateEncoder(self.names)
        # The commands come on the reader's thread (one commander), the ticks on the
        # executor's: the loop's state is touched under this lock only.
        self.loop_lock = threading.Lock()
        self.commands = CommanderInputs(self, self.inputs.params.joint_commands_topic,
                                        self.inputs.params.command_input,
                                        self.inputs.params.commander_hold_s,
                                        self.on_command, self.on_joint_commands)
        # The simulated amplifier is always live: a controller sees 'armed' at once.
        self.hardware_pub = self.create_publisher(String, HARDWARE_STATE, LATCHED_QOS)
        self.hardware_pub.publish(String(data='armed'))
        self.create_subscription(Float64, '~/impulse', self.on_impulse, 10)
        self.create_service(Trigger, 'reset', self.on_reset)
        if self.params.lockstep:
            self.clock_pub = self.create_publisher(Clock, CLOCK, 10)
            self.create_timer(self.params.lockstep_timeout / 4.0, self.on_lockstep_watch,
                              clock=self._steady())
            self.publish(self.loop.start(time.perf_counter()))
        else:
            # Real-time samples are stamped with the wall time they were due (the loop's
            # deadlines on perf_counter, mapped once onto the node's clock).
            self.clock_offset_ns = self.get_clock().now().nanoseconds - time.perf_counter_ns()
            self.create_timer(self.tick_period, self.on_tick, clock=self._steady())
        self.create_timer(1.0, self.publish_diagnostics, clock=self._steady())

    def describe(self) -> str:
        """Start-up text: rig, rate, pacing."""
        pacing = (f'lockstep (timeout {self.params.lockstep_timeout:g} s, /clock published)'
                  if self.params.lockstep else
                  f'real time x{self.params.realtime_factor:g}')
        return f'{rig_text(self, self.cfg)}, {pacing}'

    @staticmethod
    def _steady() -> RosClock:
        # Timers on the steady clock keep pacing wall time even when use_sim_time is set.
        return RosClock(clock_type=ClockType.STEADY_TIME)

    # --- sampling (the state machine is core.lockstep.SimulatorLoop) ------------------------
    def on_tick(self) -> None:
        """Real time: integrate every sample due (a late tick catches up), publish each."""
        with self.loop_lock:
            samples = self.loop.tick(time.perf_counter())
            for sample in samples:
                self.publish(sample)

    def on_command(self, data: bytes) -> None:
        """motor_command volts (serialised), when it is the active input (io.command_input);
        bytes that are no Float64 count as a refused NaN."""
        volts = float64_or_nan(data)
        self.apply(self.inputs.motor_command(volts), 'motor_command', volts)

    def on_joint_commands(self, data: bytes) -> None:
        """ros2_control's JointState command: the arm effort as volts, when active."""
        volts = self.inputs.serialised_joint_command(data, self.loop.arm_rate)
        self.apply(volts, 'joint_commands (arm effort, in volts)', volts)

    def on_impulse(self, msg: Float64) -> None:
        """A tap on the first pendulum: a torque impulse in N m s (a soak's disturbance)."""
        try:
            self.sim.impulse(msg.data)
        except ValueError as err:
            self.get_logger().warning(f'impulse refused: {err}')
            return
        self.impulses += 1

    def apply(self, volts: float | None, source: str, received: float | None) -> None:
        """Validate a command (NaN/inf refused and counted) and, in lockstep, step; None (a
        refused input) has no effect."""
        for text in self.inputs.take_warnings(time.monotonic()):
            self.get_logger().warning(text)
        if volts is None:
            return
        with self.loop_lock:
            self.publish(self.loop.on_command(volts, time.perf_counter()))
        self.command_warnings.report(self, source, received, volts, self.loop.command,
                                     self.sim.commands_rejected, self.sim.commands_clamped,
                                     'applying 0 V')

    def on_lockstep_watch(self) -> None:
        """Lockstep: advance anyway (or re-publish the held start) after the timeout."""
        timeouts = self.loop.lockstep_timeouts
        with self.loop_lock:
            self.publish(self.loop.watch(time.perf_counter()))
        if self.loop.lockstep_timeouts != timeouts and self.late_gate():
            self.get_logger().warning(
                f'late command: none within the lockstep timeout of '
                f'{self.params.lockstep_timeout:g} s, advanced with the previous one '
                f'({self.loop.lockstep_timeouts} so far)')

    def publish(self, s: Sample | None) -> None:
        """joint_states for a sample (and /clock in lockstep); nothing for None."""
        if s is None:
            return
        if self.params.lockstep:
            stamp_ns = int(round(s.t * 1e9))
        else:
            stamp_ns = int(round(self.loop.wall_time_of(s.t) * 1e9)) + self.clock_offset_ns
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        self.state_pub.publish(self.state_cdr.encode(sec, nanosec, s.position, s.velocity,
                                                     s.effort))
        if self.params.lockstep:
            # after joint_states: the controller computes while /clock goes out
            self.clock_pub.publish(Clock(clock=TimeMsg(sec=sec, nanosec=nanosec)))

    # --- services and health ---------------------------------------------------------------
    def on_reset(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Back to the configured initial state; the next publisher commands."""
        with self.loop_lock:
            self.loop.reset(self.cfg.initial_state())
        self.commands.hand_over()
        self.get_logger().info('reset to the initial state '
                               + np.array2string(self.cfg.initial_state(), precision=4))
        response.success = True
        response.message = 'reset to initial_state'
        return response

    def publish_diagnostics(self) -> None:
        """About 1 Hz: counters, timing, health."""
        rejected = self.sim.commands_rejected
        if not self.params.lockstep:
            crossing = self.late_share.update(self.loop.samples_caught_up, self.sim.steps,
                                              time.monotonic())
            if crossing:  # a share in diagnostics; the log only when it crosses the threshold
                log_crossing(self, crossing, self.late_share.text(
                    'samples (integrated late, caught up at once)')
                    + f' (period {self.tick_period * 1e3:g} ms)')
        level = (DiagnosticStatus.WARN if rejected or self.late_share.above else
                 DiagnosticStatus.OK)
        self.diag_pub.publish(diagnostic(self, level, 'simulating', {
            'sim_time_s': self.sim.t,
            'samples': self.sim.steps,
            'sample_rate_hz': self.loop.achieved_rate(),
            'commands_received': self.loop.commands_received,
            'commands_rejected': rejected,
            'commands_clamped': self.sim.commands_clamped,
            **self.inputs.report(),
            **self.commands.report(),
            'round_trip_p50_ms': percentile_ms(self.loop.round_trips, 50),
            'round_trip_p99_ms': percentile_ms(self.loop.round_trips, 99),
            'round_trip_count': len(self.loop.round_trips),
            'lockstep': self.params.lockstep,
            'lockstep_timeouts': self.loop.lockstep_timeouts,
            'late_ticks': self.loop.late_ticks,
            'samples_caught_up': self.loop.samples_caught_up,
            'late_fraction': round(self.late_share.fraction, 4),
            'resyncs': self.loop.resyncs,
            'applied_command_v': self.sim.applied,
            'impulses': self.impulses,
            'state': np.array2string(self.sim.x, precision=4),
        }, hardware_id(self, self.cfg)))

    def safe_stop(self) -> None:
        """Nothing physical to stop: the simulated amplifier is simply dropped."""
        self.loop.command = 0.0

    def destroy_node(self) -> None:
        """Stop the command reader before the node's handles go."""
        self.commands.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros simulator_node)."""
    return run(SimulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
