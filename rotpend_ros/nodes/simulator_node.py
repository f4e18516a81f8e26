"""simulator_node: the plant behind the driver's topics (hardware-in-the-loop over DDS)."""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from rotpend_ros.core.simulation import PlantSimulator
from rotpend_ros.core.stats import percentile_ms
from rotpend_ros.nodes.common import (DIAGNOSTICS_TOPIC, declare_config, diagnostic,
                                      hardware_id, run, SENSOR_QOS, STATE_PUB_QOS)

SECTIONS = ('plant', 'actuator', 'timing', 'sensing', 'simulator')


class SimulatorNode(Node):
    """Publishes joint_states per sample; applies motor_command (real-time or lockstep)."""

    def __init__(self) -> None:
        super().__init__('simulator_node')
        self.cfg = declare_config(self, SECTIONS)
        self.params = self.cfg.simulator()
        self.sim = PlantSimulator.from_config(self.cfg)
        self.names = list(self.cfg.plant().joint_names)
        self.command = 0.0
        self.commands_received = 0
        self.awaiting_command = False
        self.published_at = 0.0
        self.round_trips: deque[float] = deque(maxlen=20000)
        self.publish_times: deque[float] = deque(maxlen=2000)
        self.lockstep_timeouts = 0
        self.state_pub = self.create_publisher(JointState, 'joint_states', STATE_PUB_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.create_subscription(Float64, 'motor_command', self.on_command, SENSOR_QOS)
        self.create_service(Trigger, 'reset', self.on_reset)
        if self.params.lockstep:
            self.clock_pub = self.create_publisher(Clock, '/clock', 10)
            self.create_timer(self.params.lockstep_timeout / 4.0, self.on_lockstep_watch,
                              clock=self._steady())
            self.publish_sample()
        else:
            self.create_timer(self.cfg.dt / self.params.realtime_factor, self.on_tick,
                              clock=self._steady())
        self.create_timer(1.0, self.publish_diagnostics, clock=self._steady())

    @staticmethod
    def _steady() -> RosClock:
        # Timers on the steady clock keep pacing wall time even when use_sim_time is set.
        return RosClock(clock_type=ClockType.STEADY_TIME)

    # --- sampling ------------------------------------------------------------------------
    def on_tick(self) -> None:
        """Real time: integrate one sample with the latest command, then publish."""
        self.sim.advance(self.command)
        self.publish_sample()

    def on_command(self, msg: Float64) -> None:
        """Validate a command (NaN/inf refused and counted) and, in lockstep, step."""
        self.commands_received += 1
        self.command = self.sim.accept(msg.data)
        if self.awaiting_command:
            self.round_trips.append(time.perf_counter() - self.published_at)
            self.awaiting_command = False
            if self.params.lockstep:
                self.sim.advance(self.command)
                self.publish_sample()

    def on_lockstep_watch(self) -> None:
        """Lockstep: advance anyway when no command came within the timeout.

        Until the first command arrives the simulation holds at its initial state and only
        re-publishes it: a controller still starting up (seconds for its imports) must not
        find a tilted pendulum already fallen, and a run's start must not depend on how fast
        the other process came up.
        """
        if time.perf_counter() - self.published_at <= self.params.lockstep_timeout:
            return
        if self.commands_received == 0:
            self.publish_sample()
        else:
            self.lockstep_timeouts += 1
            self.awaiting_command = False
            self.sim.advance(self.command)
            self.publish_sample()

    def publish_sample(self) -> None:
        """joint_states for the current sample (and /clock in lockstep)."""
        s = self.sim.sample()
        msg = JointState()
        if self.params.lockstep:
            stamp = Time(nanoseconds=int(round(s.t * 1e9))).to_msg()
            self.clock_pub.publish(Clock(clock=stamp))
        else:
            stamp = self.get_clock().now().to_msg()
        msg.header.stamp = stamp
        msg.name = self.names
        msg.position = s.position.tolist()
        msg.velocity = s.velocity.tolist()
        msg.effort = s.effort.tolist()
        self.published_at = time.perf_counter()
        self.awaiting_command = True
        self.publish_times.append(self.published_at)
        self.state_pub.publish(msg)

    # --- services and health ---------------------------------------------------------------
    def on_reset(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Back to the configured initial state."""
        self.sim.reset(self.cfg.initial_state())
        self.command = 0.0
        response.success = True
        response.message = 'reset to initial_state'
        return response

    def achieved_rate(self) -> float:
        """Samples per wall second over the last publishes, Hz."""
        times = self.publish_times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def publish_diagnostics(self) -> None:
        """About 1 Hz: counters, timing, health."""
        rejected = self.sim.commands_rejected
        level = DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK
        self.diag_pub.publish(diagnostic(self, level, 'simulating', {
            'sim_time_s': self.sim.t,
            'samples': self.sim.steps,
            'sample_rate_hz': self.achieved_rate(),
            'commands_received': self.commands_received,
            'commands_rejected': rejected,
            'commands_clamped': self.sim.commands_clamped,
            'round_trip_p50_ms': percentile_ms(self.round_trips, 50),
            'round_trip_p99_ms': percentile_ms(self.round_trips, 99),
            'round_trip_count': len(self.round_trips),
            'lockstep': self.params.lockstep,
            'lockstep_timeouts': self.lockstep_timeouts,
            'applied_command_v': self.sim.applied,
            'state': np.array2string(self.sim.x, precision=4),
        }, hardware_id(self, self.cfg)))

    def safe_stop(self) -> None:
        """Nothing physical to stop: the simulated amplifier is simply dropped."""
        self.command = 0.0


def main(args: list[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros simulator_node)."""
    return run(SimulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
