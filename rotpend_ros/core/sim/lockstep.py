"""The simulator node's sample pacing, real time or lockstep, without ROS.

simulator_node is glue around :class:`SimulatorLoop`: it publishes every Sample this class
returns (stamped with simulated time in lockstep) and passes in commands and the times of its
timers; the state machine itself is tested in core.

Real time runs on absolute deadlines: sample k is due ``k dt / realtime_factor`` after an
epoch set by the first tick (which takes one sample, half a period after it was due, so timer
jitter of up to half a period never doubles or drops a sample), and each tick integrates every
sample due by then.  A late or missed timer tick costs a burst of samples, never plant time:
the plant is never a sample behind the wall clock (plus the tick's latency), and its samples are
stamped with the wall time they were due (:meth:`SimulatorLoop.wall_time_of`).  A stall longer
than :data:`MAX_CATCH_UP` samples (a suspended process) is not integrated in one burst: the
deadlines restart from the late tick (counted in ``resyncs``).

Lockstep: publish a sample, wait for its command (or ``timeout`` of wall time), apply it and
publish the next.  Until the first command arrives the simulation holds its initial state and
re-publishes it every timeout, so a controller that is slow to start finds the pendulum where
the config put it and a run's start does not depend on how fast the other process came up.
"""
from __future__ import annotations

import math
from collections import deque

from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.sim.simulation import PlantSimulator, Sample


#: most samples one late real-time tick integrates; longer stalls restart the deadlines
MAX_CATCH_UP = 50


class SimulatorLoop:
    """When to advance the simulation and publish a sample.

    Parameters
    ----------
    sim : PlantSimulator
        The simulation it advances.
    lockstep : bool
        Advance once per received command (else once per real-time tick).
    timeout : float
        Lockstep: advance anyway after this wall time without a command, s.
    realtime_factor : float
        Real time: simulated seconds per wall second.
    """

    def __init__(self, sim: PlantSimulator, lockstep: bool, timeout: float,
                 realtime_factor: float = 1.0) -> None:
        self.sim = sim
        self.lockstep = lockstep
        self.timeout = timeout
        self.realtime_factor = realtime_factor
        self.epoch: float | None = None
        self.late_ticks = 0
        self.samples_caught_up = 0
        self.resyncs = 0
        self.command = 0.0
        self.commands_received = 0
        self.lockstep_timeouts = 0
        self.awaiting_command = False
        self.published_at = 0.0
        self.last_sample: Sample | None = None
        self.round_trips: deque[float] = deque(maxlen=20000)
        self.publish_times: deque[float] = deque(maxlen=2000)

    def start(self, now: float) -> Sample | None:
        """The first sample to publish at start (lockstep only; real time waits for a tick)."""
        return self._publish(now) if self.lockstep else None

    def tick(self, now: float) -> list[Sample]:
        """Real time: integrate every sample due by ``now`` (wall s) with the latest command;
        the samples to publish, oldest first (none if the tick came early)."""
        period = self.sim.dt / self.realtime_factor
        if self.epoch is None:
            self._anchor(now, period)
        behind = math.floor((now - self.epoch) / period) - self.sim.steps
        if behind > MAX_CATCH_UP:
            self.resyncs += 1
            self._anchor(now, period)
            behind = 1
        if behind > 1:
            self.late_ticks += 1
            self.samples_caught_up += behind - 1
        out = []
        for _ in range(max(behind, 0)):
            self.sim.advance(self.command)
            out.append(self._publish(now))
        return out

    def _anchor(self, now: float, period: float) -> None:
        # This tick is the next sample's, half a period after its due time: ticks up to half
        # a period early or late then still give exactly one sample each.
        self.epoch = now - (self.sim.steps + 1.5) * period

    def wall_time_of(self, t: float) -> float:
        """Real time: the wall time (the ticks' clock, s) at which plant time ``t`` was due."""
        if self.epoch is None:
            raise RuntimeError('no real-time tick yet')
        return self.epoch + t / self.realtime_factor

    def on_command(self, volts: float, now: float) -> Sample | None:
        """A received command (validated and counted); in lockstep the next sample."""
        self.commands_received += 1
        self.command = self.sim.accept(volts)
        if not self.awaiting_command:
            return None
        self.round_trips.append(now - self.published_at)
        self.awaiting_command = False
        if not self.lockstep:
            return None
        self.sim.advance(self.command)
        return self._publish(now)

    def watch(self, now: float) -> Sample | None:
        """Lockstep timer: the sample to publish when no command came within the timeout
        (the held initial state again until the first command, else the next one)."""
        if not self.lockstep or now - self.published_at <= self.timeout:
            return None
        if self.commands_received:
            self.lockstep_timeouts += 1
            self.awaiting_command = False
            self.sim.advance(self.command)
        return self._publish(now)

    def reset(self, x0: Array) -> None:
        """Back to ``x0`` (rad, rad/s) with a zero command; real-time deadlines restart."""
        self.sim.reset(x0)
        self.command = 0.0
        self.epoch = None

    @property
    def arm_rate(self) -> float:
        """Measured arm rate of the latest published sample, rad/s (0 before the first)."""
        return 0.0 if self.last_sample is None else float(self.last_sample.velocity[0])

    def achieved_rate(self) -> float:
        """Samples per wall second over the last publishes, Hz."""
        times = self.publish_times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def _publish(self, now: float) -> Sample:
        self.published_at = now
        self.awaiting_command = True
        self.publish_times.append(now)
        self.last_sample = self.sim.sample()
        return self.last_sample
