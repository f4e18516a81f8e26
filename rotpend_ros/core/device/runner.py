"""The device emulator in real time on a transport: :class:`EmulatorRunner` clocks a
:class:`~rotpend_ros.core.device.emulator.DeviceEmulator` on absolute deadlines, applies the
encoding-level faults (dropped, corrupted and noise frames, disconnect) and logs every received
Command with its host monotonic arrival time (core/device/wire_log.py), which is the
measurement on the wire the tests use."""
from __future__ import annotations

import random
import threading
import time
from typing import Callable

from rotpend_ros.core.device.emulator import DeviceEmulator
from rotpend_ros.core.device.wire_log import WireLog
from rotpend_ros.core.link.transport import (CanTransport, SerialTransport, Transport,
                                             TransportError)
from rotpend_ros.core.wire import (CanFrame, Command, encode_serial, Feedback, Heartbeat,
                                   Message)
from rotpend_ros.core.wrapping import wrap_deg

#: most Feedbacks sent at once after a stall of the emulator process (50 ms at 500 Hz)
MAX_BURST = 25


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
