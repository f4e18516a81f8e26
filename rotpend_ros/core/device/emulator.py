"""The firmware twin: a simulated rig behind wire protocol v1, with fault injection.

:class:`DeviceEmulator` is the device's logic, clocked by its caller: :meth:`~DeviceEmulator.
receive` takes host messages, :meth:`~DeviceEmulator.tick` samples the encoders (quantised, signed,
offset, wrapped at the counter width: core/measure/encoder.py) into a Feedback and then drives the
plant (core/sim/simulation.py) for one sample with the set-point received before the tick, so a
set-point computed from sample k acts over [k+1, k+2), as in the simulator with one sample of
command delay. The amplifier clamps its current to the configured limit (OVER_CURRENT set while it
clamps) and has its own watchdog: no Command or Heartbeat within ``emulator.watchdog_timeout``
forces zero current and reports WATCHDOG until the next valid host message; it drives again only on
a Command with ENABLE.

:class:`~rotpend_ros.core.device.runner.EmulatorRunner` puts it on a transport in real time;
:mod:`rotpend_ros.core.device.wire_log` is the log of what it received.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from rotpend_ros.core.model.actuators import CurrentAmplifier
from rotpend_ros.core.measure.encoder import EncoderChannel
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec
from rotpend_ros.core.measure.sensing import SensingParams
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.wire import (Command, Feedback, Heartbeat, Message, SetpointMode, Status,
                                   WireConfig)
from rotpend_ros.core.wire.setpoint import amps_to_ma, current_limit_ma, SetpointConverter

U32 = 1 << 32
#: a hand on the rig (settle): the joint rates kept per sample
HAND_DAMPING = 0.97


@dataclass(frozen=True)
class EmulatorParams:
    """device_emulator settings (section ``emulator``); the wire keys come from ``driver``."""

    watchdog_timeout: float = field(default=0.1, metadata=spec(
        'device watchdog: no Command or Heartbeat for this long -> zero current', 's',
        0.001, 60.0))
    counter_offsets: tuple[float, ...] = field(default=(), metadata=spec(
        'power-up value of each encoder counter register (empty: 0)', 'counts', 0.0,
        float(U32 - 1)))
    clock_start_us: int = field(default=0, metadata=spec(
        'device clock at power-up (tests the u32 wrap)', 'us', 0, U32 - 1))
    current_sensor: bool = field(default=True, metadata=spec(
        'report the motor current in each Feedback'))
    current_scale: float = field(default=1.0, metadata=spec(
        'current mode: the amplifier delivers this times the commanded current (its gain off '
        'calibration; an off-model K_A for identification)', '', 0.1, 10.0))
    clock_ppm: float = field(default=0.0, metadata=spec(
        'device oscillator error: its clock, and so its sample timer, runs this much fast '
        '(negative: slow) against real (host) time', 'ppm', -10000.0, 10000.0))


@dataclass
class FaultInjection:
    """Device faults, switchable at run time.

    Attributes
    ----------
    drop_rate : float
        Probability that a Feedback is not sent.
    corrupt_rate : float
        Probability that a Feedback is sent corrupted (serial: CRC flipped; CAN: status frame
        with a wrong DLC), so the host decoder refuses it.
    bus_error_rate : float
        Probability per sample of line noise (serial: garbage bytes; CAN: a frame with a wrong
        DLC on an unused identifier and one on the feedback identifier).
    frozen : set of int
        Channels whose counter register stops changing (a broken encoder).
    muted : bool
        No Feedback at all (encoder link dead, commands still received).
    amp_fault : bool
        Report AMP_FAULT and drive no current.
    over_current : bool
        A short or a stalled motor: while the amplifier drives, its current sensor reads
        beyond the current limit (OVER_CURRENT reported, the reading at 1.5 times the limit);
        the amplifier clamps as always and drives on, so zeroing the output is the host's job.
    lose_disables : int
        The next this many host Commands with ENABLE=0 are lost on the way in (as a corrupted
        byte would lose them): the device never sees them.
    seed : int
        Random seed of the rates.
    """

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    bus_error_rate: float = 0.0
    frozen: set[int] = field(default_factory=set)
    muted: bool = False
    amp_fault: bool = False
    over_current: bool = False
    lose_disables: int = 0
    seed: int = 0


@dataclass
class EmulatorCounters:
    """Device-side counters."""

    samples: int = 0
    feedback_sent: int = 0
    feedback_dropped: int = 0
    feedback_corrupted: int = 0
    noise_injected: int = 0
    commands: int = 0
    heartbeats: int = 0
    mode_errors: int = 0
    watchdog_trips: int = 0
    over_current_samples: int = 0
    overruns: int = 0
    feedback_skipped: int = 0
    send_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        """Counters by name."""
        return dict(self.__dict__)


class DeviceEmulator:
    """Device logic: encoders, amplifier with current limit, watchdog (see module docstring).

    Parameters
    ----------
    rig : Rig
        Plant, actuator and voltage limit of the configured rig.
    channels : list of EncoderChannel
        One encoder per joint, arm first (counts per revolution, width, sign, power-up value).
    converter : SetpointConverter
        Meaning of the set-point (current mA or duty), shared with the driver.
    dt : float
        Sample period, s.
    x0 : array
        Initial state, rad and rad/s.
    params : EmulatorParams
        Watchdog, clock and sensor settings.
    substeps : int
        RK4 sub-steps per sample.
    faults : FaultInjection or None
        Initial faults (none by default).
    """

    def __init__(self, rig: Rig, channels: list[EncoderChannel], converter: SetpointConverter,
                 dt: float, x0: Array, params: EmulatorParams = EmulatorParams(),
                 substeps: int = 4, faults: FaultInjection | None = None) -> None:
        self.rig = rig
        self.channels = list(channels)
        self.power_up_counts = [ch.offset_counts for ch in channels]
        self.converter = converter
        self.dt = dt
        # One oscillator drives the sample timer and the clock: with clock_ppm > 0 the device
        # samples every dt of its own time, which is real_dt < dt of real time.
        self.real_dt = dt / (1.0 + params.clock_ppm * 1e-6)
        self.params = params
        self.faults = faults or FaultInjection()
        self.wire = WireConfig(len(channels), channels[0].counter_bits)
        # The simulator's own estimator is unused: the emulator quantises through its channels.
        self.sim = PlantSimulator(rig, SensingParams(), self.real_dt, x0, 0, substeps)
        self.clock_origin = 0.0  # plant time of the last power-up, s
        self.hand_until = -math.inf  # plant time until which a hand damps the joints, s
        self.counters = EmulatorCounters()
        self.enabled = False
        self.setpoint = 0
        self.applied_setpoint = 0
        self.watchdog_tripped = True  # no host yet
        self.over_current = False
        self.last_host_t: float | None = None
        self.seq = 0
        self._frozen_counts: dict[int, int] = {}

    @property
    def x(self) -> Array:
        """True plant state, rad and rad/s."""
        return self.sim.x

    @property
    def t(self) -> float:
        """Device clock since power-up, s (its own oscillator: see ``clock_ppm``)."""
        return (self.sim.t - self.clock_origin) * (1.0 + self.params.clock_ppm * 1e-6)

    def settle(self, duration: float = 3.0) -> None:
        """A hand stops the rig for ``duration`` s of plant time: every joint's rate loses 3 %
        per sample (a critically damped settle to hanging in about a second), between the
        identification runs on a bench. Never a jump: the counters move as a hand moves them."""
        self.hand_until = self.sim.t + duration

    def impulse(self, n_m_s: float, joint: int = 1) -> None:
        """A tap of ``n_m_s`` (N m s) on ``joint`` (default the pendulum): the soak's
        disturbance (PlantSimulator.impulse)."""
        self.sim.impulse(n_m_s, joint)

    def power_cycle(self) -> None:
        """The board restarts with the plant where it is: output off, counters back at their
        power-up values, clock and sample numbers from the start, no host heard yet."""
        for i, ch in enumerate(self.channels):
            moved = ch.angle_to_count(float(self.sim.x[i])) - ch.offset_counts
            self.channels[i] = dataclasses.replace(ch, offset_counts=self.power_up_counts[i]
                                                   - moved)
        self.clock_origin = self.sim.t
        self.seq = 0
        self.enabled, self.setpoint, self.applied_setpoint = False, 0, 0
        self.watchdog_tripped, self.last_host_t = True, None
        self._frozen_counts.clear()

    def receive(self, msg: Message, now: float) -> None:
        """Take a host message that arrived at ``now`` (s, any monotonic clock)."""
        if isinstance(msg, Heartbeat):
            self.counters.heartbeats += 1
        elif isinstance(msg, Command):
            self.counters.commands += 1
            if msg.mode is not self.converter.mode:
                self.counters.mode_errors += 1
                self.enabled, self.setpoint = False, 0
            else:
                self.enabled, self.setpoint = msg.enable, msg.setpoint
        else:
            return
        self.last_host_t = now
        self.watchdog_tripped = False

    def tick(self, now: float) -> Feedback:
        """Sample the encoders at ``now`` (s), then drive the plant for one sample."""
        self._check_watchdog(now)
        fb = self._feedback()
        self.counters.samples += 1
        self.seq = (self.seq + 1) & 0xFFFF
        self.applied_setpoint = self._drive_setpoint()
        volts = self.converter.to_volts(self.applied_setpoint)
        if self.converter.mode is SetpointMode.CURRENT_MA:
            volts *= self.params.current_scale
        self.sim.advance(volts)
        if self.sim.t < self.hand_until:
            self.sim.x[self.rig.n_dof:] *= HAND_DAMPING
        return fb

    def _check_watchdog(self, now: float) -> None:
        if self.watchdog_tripped or self.last_host_t is None:
            return
        if now - self.last_host_t > self.params.watchdog_timeout:
            self.watchdog_tripped = True
            self.enabled = False
            self.setpoint = 0
            self.counters.watchdog_trips += 1

    def _drive_setpoint(self) -> int:
        if self.faults.amp_fault:
            # The amplifier's fault disarms the board: after it clears, the output stays off
            # until a Command with ENABLE (as the reference firmware does).
            self.enabled, self.setpoint = False, 0
        if not self.enabled or self.watchdog_tripped:
            self.over_current = False
            return 0
        limit = self._current_limit_setpoint()
        self.over_current = abs(self.setpoint) > limit or self.faults.over_current
        self.counters.over_current_samples += self.over_current
        return max(-limit, min(limit, self.setpoint))

    def _current_limit_amps(self) -> float:
        """The amplifier's current limit, A (a voltage drive: the stall current at the limit
        voltage)."""
        actuator = self.rig.actuator
        if isinstance(actuator, CurrentAmplifier):
            return actuator.params.current_limit
        return abs(actuator.current(self.rig.voltage_limit, 0.0))

    def _current_limit_setpoint(self) -> int:
        """Largest set-point the amplifier drives (its current limit in set-point units)."""
        actuator = self.rig.actuator
        if isinstance(actuator, CurrentAmplifier):
            limit_a = actuator.params.current_limit
            if self.converter.mode.name == 'CURRENT_MA':
                return current_limit_ma(limit_a)
            return abs(self.converter.to_setpoint(limit_a / actuator.params.k_a))
        return self.converter.limit

    def _feedback(self) -> Feedback:
        n = self.rig.n_dof
        counts = []
        for i, channel in enumerate(self.channels):
            value = channel.angle_to_counter(float(self.sim.x[i]))
            if i in self.faults.frozen:
                value = self._frozen_counts.setdefault(i, value)
            else:
                self._frozen_counts.pop(i, None)
            counts.append(value)
        status = Status(0)
        if self.enabled and not self.watchdog_tripped and not self.faults.amp_fault:
            status |= Status.ENABLED
        if self.faults.amp_fault:
            status |= Status.AMP_FAULT
        if self.over_current:
            status |= Status.OVER_CURRENT
        if self.watchdog_tripped and self.last_host_t is not None:
            status |= Status.WATCHDOG
        current = None
        if self.params.current_sensor:
            amps = self.rig.actuator.current(self.converter.to_volts(self.applied_setpoint),
                                             float(self.sim.x[n]))
            current = amps_to_ma(amps)
            if self.faults.over_current and self.over_current:
                current = amps_to_ma(math.copysign(1.5 * self._current_limit_amps(),
                                                   self.applied_setpoint or 1))
        stamp = (self.params.clock_start_us + round(self.t * 1e6)) % U32
        return Feedback(self.seq, tuple(counts), status, current, stamp)
