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

:class:`EmulatorRunner` puts it on a transport in real time (absolute deadlines), applies the
encoding-level faults (dropped, corrupted and noise frames, disconnect) and logs every received
Command with its host monotonic arrival time, which is the measurement on the wire the tests use.
"""
from __future__ import annotations

import dataclasses
import math
import random
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, IO, Iterable

from rotpend_ros.core.model.actuators import CurrentAmplifier
from rotpend_ros.core.measure.encoder import EncoderChannel
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec
from rotpend_ros.core.measure.sensing import SensingParams
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.link.transport import (CanTransport, SerialTransport, Transport,
                                             TransportError)
from rotpend_ros.core.wire import (
    CanFrame, Command, encode_serial, Feedback, Heartbeat, Message, SetpointMode, Status,
    WireConfig)
from rotpend_ros.core.wire.setpoint import amps_to_ma, current_limit_ma, SetpointConverter
from rotpend_ros.core.wrapping import wrap_deg

U32 = 1 << 32
#: most Feedbacks sent at once after a stall of the emulator process (50 ms at 500 Hz)
MAX_BURST = 25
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


@dataclass
class CommandRecord:
    """A Command as the device received it, with its host monotonic arrival time (s)."""

    t: float
    seq: int
    enable: bool
    setpoint: int


class WireLog:
    """Received Commands, Heartbeats and device events, as text lines (``C t seq enable
    setpoint``, ``H t seq``, ``E t name detail``), written as they happen so another process
    can read them."""

    def __init__(self, stream: IO[str] | None, keep: bool | None = None) -> None:
        self.stream = stream
        # Kept in memory for in-process readers; a process that writes a file (the
        # device_emulator) keeps nothing, or a soak would see its memory grow 3 MB a minute.
        self.keep = stream is None if keep is None else keep
        self.n_commands = 0
        self.commands: list[CommandRecord] = []
        self.heartbeats: list[float] = []
        self.events: list[tuple[float, str, str]] = []

    def command(self, t: float, msg: Command) -> None:
        self.n_commands += 1
        if self.keep:
            self.commands.append(CommandRecord(t, msg.seq, msg.enable, msg.setpoint))
        if self.stream is not None:
            self.stream.write(f'C {t:.6f} {msg.seq} {int(msg.enable)} {msg.setpoint}\n')

    def heartbeat(self, t: float, msg: Heartbeat) -> None:
        if self.keep:
            self.heartbeats.append(t)
        if self.stream is not None:
            self.stream.write(f'H {t:.6f} {msg.seq}\n')

    def event(self, t: float, name: str, detail: str = '') -> None:
        self.events.append((t, name, detail))
        if self.stream is not None:
            self.stream.write(f'E {t:.6f} {name} {detail}\n')
            self.stream.flush()

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()


def parse_wire_lines(lines: Iterable[str]) -> tuple[list[CommandRecord],
                                                    list[tuple[float, str, str]]]:
    """Commands and events of lines written by :class:`WireLog` (other lines skipped)."""
    commands, events = [], []
    for line in lines:
        parts = line.split()
        if len(parts) >= 5 and parts[0] == 'C':
            commands.append(CommandRecord(float(parts[1]), int(parts[2]), parts[3] == '1',
                                          int(parts[4])))
        elif len(parts) >= 3 and parts[0] == 'E':
            events.append((float(parts[1]), parts[2], ' '.join(parts[3:])))
    return commands, events


def read_wire_log(path: str) -> tuple[list[CommandRecord], list[tuple[float, str, str]]]:
    """Commands and events of a log written by :class:`WireLog`."""
    with open(path, encoding='utf-8') as stream:
        return parse_wire_lines(stream)


class EmulatorRunner:
    """Real-time device loop on absolute deadlines over a transport.

    Parameters
    ----------
    emulator : DeviceEmulator
        The device logic.
    open_link : callable
        Opens the transport (called again after an injected disconnect).
    log : WireLog
        Where received Commands and events go.
    """

    def __init__(self, emulator: DeviceEmulator, open_link: Callable[[], Transport],
                 log: WireLog | None = None) -> None:
        self.emu = emulator
        self.open_link = open_link
        self.log = log or WireLog(None)
        self.link: Transport | None = None
        self.rng = random.Random(emulator.faults.seed)
        self.stop_event = threading.Event()
        self._actions: list[tuple[float, Callable[[], None]]] = []
        self._start = time.monotonic()
        self._lock = threading.Lock()
        self._offline_until = 0.0

    def schedule(self, action: Callable[[], None], after_s: float = 0.0) -> None:
        """Run ``action`` in the loop thread before the first sample at least ``after_s``
        seconds after the loop started (0: the next sample); thread-safe."""
        with self._lock:
            self._actions.append((after_s, action))

    def disconnect(self, seconds: float) -> None:
        """Close the port now and reopen it after ``seconds`` (loop thread only)."""
        self._close()
        self._offline_until = time.monotonic() + seconds
        self.log.event(time.monotonic(), 'disconnect', f'{seconds}')

    def run(self, duration_s: float | None = None) -> None:
        """Sample until :attr:`stop_event` is set or ``duration_s`` elapsed; closes the link."""
        dt = self.emu.real_dt
        start = self._start = time.monotonic()
        k = 0
        try:
            self.link = self.open_link()
            self.log.event(time.monotonic(), 'open')
            while not self.stop_event.is_set():
                deadline = start + k * dt
                self._serve_until(deadline)
                now = time.monotonic()
                # A board's sample timer never misses: every sample instant that has passed is
                # sampled, so the plant and the device clock stay on real time, and a stall of
                # this process only delays the sending (a burst, as a stalled host would see
                # it). Beyond MAX_BURST samples the oldest are taken but not sent.
                passed = max(0, int((now - deadline) / dt))
                if passed:
                    self.emu.counters.overruns += 1
                self._run_actions()
                for j in range(passed + 1):
                    self._sample(now, send=passed - j < MAX_BURST)
                k += passed + 1
                if duration_s is not None and now - start >= duration_s:
                    break
        finally:
            self._close()
            self.log.flush()

    def _run_actions(self) -> None:
        elapsed = time.monotonic() - self._start
        with self._lock:
            due = [a for t, a in self._actions if t <= elapsed]
            self._actions = [(t, a) for t, a in self._actions if t > elapsed]
        for action in due:
            action()

    def _serve_until(self, deadline: float) -> None:
        while True:
            remaining = deadline - time.monotonic()
            if self.link is None:
                self._reopen_if_due()
                if remaining > 0:
                    self.stop_event.wait(min(remaining, 0.005))
                    continue
                return
            try:
                msgs = self.link.poll(max(0.0, remaining))
            except TransportError as exc:
                self.log.event(time.monotonic(), 'link_error', str(exc).replace('\n', ' '))
                self._close()
                continue
            now = time.monotonic()
            for msg in msgs:
                if self._lost_on_the_way_in(msg, now):
                    continue
                if isinstance(msg, Command):
                    self.log.command(now, msg)
                elif isinstance(msg, Heartbeat):
                    self.log.heartbeat(now, msg)
                self.emu.receive(msg, now)
            if remaining <= 0:
                return

    def _lost_on_the_way_in(self, msg: Message, now: float) -> bool:
        faults = self.emu.faults
        if isinstance(msg, Command) and not msg.enable and faults.lose_disables > 0:
            faults.lose_disables -= 1
            self.log.event(now, 'lost_disable', f'seq {msg.seq}')
            return True
        return False

    def _reopen_if_due(self) -> None:
        if time.monotonic() < self._offline_until:
            return
        try:
            self.link = self.open_link()
            self.log.event(time.monotonic(), 'open')
        except TransportError:
            self._offline_until = time.monotonic() + 0.1

    def _sample(self, now: float, send: bool = True) -> None:
        was_tripped = self.emu.watchdog_tripped
        fb = self.emu.tick(now)
        if self.emu.watchdog_tripped and not was_tripped:
            self.log.event(now, 'watchdog_trip')
        faults = self.emu.faults
        if not send:
            self.emu.counters.feedback_skipped += 1
            return
        if self.link is None:
            return
        try:
            if self.rng.random() < faults.bus_error_rate:
                self._send_noise()
            if faults.muted or self.rng.random() < faults.drop_rate:
                self.emu.counters.feedback_dropped += 1
            elif self.rng.random() < faults.corrupt_rate:
                self._send_corrupt(fb)
            else:
                self.link.send(fb)
                self.emu.counters.feedback_sent += 1
        except TransportError as exc:
            self.emu.counters.send_errors += 1
            self.log.event(now, 'link_error', str(exc).replace('\n', ' '))
            self._close()
            self._offline_until = time.monotonic() + 0.1
        self.log.flush()

    def _send_corrupt(self, fb: Feedback) -> None:
        self.emu.counters.feedback_corrupted += 1
        link = self.link
        if isinstance(link, SerialTransport):
            frame = bytearray(encode_serial(fb, link.wire))
            frame[-1] ^= 0x01
            link.send_raw(bytes(frame))
        elif isinstance(link, CanTransport):
            link.send_frame(CanFrame(link.ids.feedback, bytes([fb.seq & 0xFF]) * 3))

    def _send_noise(self) -> None:
        self.emu.counters.noise_injected += 1
        link = self.link
        if isinstance(link, SerialTransport):
            link.send_raw(bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(1, 24))))
        elif isinstance(link, CanTransport):
            link.send_frame(CanFrame(0x7FF, b'\x00'))
            link.send_frame(CanFrame(link.ids.feedback_ext, b'\x01'))

    def _close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None

    def report(self) -> dict[str, object]:
        """Counters and final state for the exit summary."""
        x = self.emu.x
        return {**self.emu.counters.as_dict(), 'device_t_s': round(self.emu.t, 6),
                'state': [round(float(v), 6) for v in x],
                'pendulum_wrapped_deg': [round(float(wrap_deg(a)), 3)
                                         for a in x[1:self.emu.rig.n_dof]],
                'commands_logged': self.log.n_commands}
