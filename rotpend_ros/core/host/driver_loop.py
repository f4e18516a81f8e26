"""The driver's I/O: one thread on absolute deadlines between a transport and DriverCore.

Each period (the sample period) the thread receives every device message until the deadline,
hands each Feedback to the core and to ``on_sample`` (driver_node publishes joint_states there),
runs the core's time checks, and makes sure the device hears from the host: a Command at once
when the output must change to zero (fault, disarm, a device still reporting ENABLED after a
disable) and otherwise a Command repeating the current state at least every
``heartbeat_period``.  The host never sends bare Heartbeats: a disarmed host keeps sending
ENABLE=0 Commands, so a device that missed one disable (a corrupted frame is enough) hears it
again within one keep-alive period.  A motor_command is sent the moment it arrives
(:meth:`DriverLoop.command`, from the caller's thread), so the set-point reaches the device one
sample after the state it was computed from.

The keep-alive holds from :meth:`DriverLoop.connect` (configure) to :meth:`DriverLoop.close`
(cleanup): the thread starts at configure and runs, disarmed, through the inactive state.

When the transport fails the core faults (zero output; the device's own watchdog zeroes the
amplifier since nothing reaches it) and the thread reopens the link every
``reconnect_period``; the fault stays latched until clear_fault, and then enable.
Every exit of the thread, exceptions included, tries to leave a zero Command on the wire.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

from rotpend_ros.core.host.driver import DriverCore, DriverSample, Gaps
from rotpend_ros.core.host.faults import Fault
from rotpend_ros.core.stats import percentile_ms
from rotpend_ros.core.link.transport import Transport, TransportError
from rotpend_ros.core.wire import Command, Feedback, Heartbeat

MCL_CURRENT = 1
MCL_FUTURE = 2
log = logging.getLogger(__name__)


def set_realtime(priority: int) -> str:
    """Put the calling thread on SCHED_FIFO at ``priority``; '' or the reason it failed."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f'SCHED_FIFO {priority} not permitted: {exc}'
    return ''


def lock_memory() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE); '' or the reason it failed."""
    libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        return f'mlockall not permitted: {os.strerror(ctypes.get_errno())}'
    return ''


def unlock_memory() -> None:
    """munlockall(): undo :func:`lock_memory` (a process about to exit)."""
    ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True).munlockall()


@dataclass
class LoopStats:
    """Timing and link counters of the I/O thread."""

    cycles: int = 0
    overruns: int = 0
    late_max_s: float = 0.0
    reconnects: int = 0
    reconnect_attempts: int = 0
    send_errors: int = 0

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def _rate(times: deque[float]) -> float:
    """Events per second over the recorded times, Hz (0 with fewer than two)."""
    if len(times) < 2 or times[-1] <= times[0]:
        return 0.0
    return (len(times) - 1) / (times[-1] - times[0])


class DriverLoop:
    """Runs the driver's I/O thread; thread-safe entry points for the node.

    Parameters
    ----------
    core : DriverCore
        The safety logic and conversions.
    open_link : callable
        Opens the transport (TransportError if it cannot).
    dt : float
        Loop period, s (the device's sample period).
    on_sample : callable
        Called in the I/O thread with each published sample.
    warn : callable
        Receives warning texts (RT priority refused, link lost).
    error : callable
        Receives the text of each fault the core latches (kind and reason), called in the
        I/O thread after the zero output for it is on the wire.
    """

    def __init__(self, core: DriverCore, open_link: Callable[[], Transport], dt: float,
                 on_sample: Callable[[DriverSample], None] = lambda s: None,
                 warn: Callable[[str], None] = log.warning,
                 error: Callable[[str], None] = log.error) -> None:
        self.core = core
        self.open_link = open_link
        self.dt = dt
        self.on_sample = on_sample
        self.warn = warn
        self.error = error
        self.stats = LoopStats()
        self.lock = threading.RLock()
        self.link: Transport | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_tx = -1e9
        self._sent_driving: bool | None = None
        self._next_reconnect = 0.0
        self.rt_warnings: list[str] = []
        self._sample_at: float | None = None  # arrival of the latest Feedback not yet answered
        self.round_trips: deque[float] = deque(maxlen=5000)
        self.sample_times: deque[float] = deque(maxlen=1000)

    # --- lifecycle ---------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        """Open the link and calibrate on the first Feedback (configure).

        Raises
        ------
        TransportError
            If the link cannot be opened or no Feedback arrives within ``timeout_s``.
        """
        link = self.open_link()
        deadline = time.monotonic() + timeout_s
        keep_alive = self.core.params.heartbeat_period
        try:
            link.send(self.core.next_command())  # disarmed: ENABLE=0, the device's zero
            self._last_tx = time.monotonic()
            while not self.core.calibrated:
                now = time.monotonic()
                if now >= deadline:
                    raise TransportError(f'not calibrated within {timeout_s} s: '
                                         f'{self.core.calibration_problem()}')
                wait = min(deadline, self._last_tx + keep_alive) - now
                for msg in link.poll(max(0.0, wait)):
                    if isinstance(msg, Feedback):
                        self.core.on_feedback(msg, time.monotonic())
                if time.monotonic() - self._last_tx >= keep_alive:
                    link.send(self.core.next_command())
                    self._last_tx = time.monotonic()
        except TransportError:
            link.close()
            raise
        self.link = link
        self._sent_driving = False

    def start(self, rt_priority: int = 0, mlock: bool = False) -> None:
        """Start the I/O thread (configure, right after :meth:`connect`)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(rt_priority, mlock),
                                        name='driver-io', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Disarm, send zero and stop the thread; the link stays open (silent from now on)."""
        self.zero()
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        """Stop and close the link (cleanup); idempotent."""
        self.stop()
        with self.lock:
            if self.link is not None:
                self.link.close()
                self.link = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # --- entry points for the node (any thread) -------------------------------------------------
    def command(self, volts: float) -> float:
        """A motor_command (V) arrived: validate it and send the set-point now; returns the
        accepted volts (0 for NaN/inf, clamped to the voltage limit)."""
        with self.lock:
            now = time.monotonic()
            if self._sample_at is not None:
                self.round_trips.append(now - self._sample_at)  # sample in, its command back
                self._sample_at = None
            accepted = self.core.on_command(volts, now)
            if self.core.driving:
                self._send_command()
            return accepted

    def arm_rate(self) -> float:
        """Measured arm rate of the latest device sample, rad/s (0 before the first)."""
        with self.lock:
            sample = self.core.last_sample
        return 0.0 if sample is None else float(sample.velocity[0])

    def enable(self, on: bool) -> tuple[bool, str]:
        """Arm or disarm; the device hears the change at once."""
        with self.lock:
            result = self.core.enable(on, time.monotonic())
            self._send_command()
            return result

    def clear_fault(self) -> tuple[bool, str]:
        """Clear latched faults (stays disarmed)."""
        with self.lock:
            result = self.core.clear_fault(time.monotonic())
            self._send_command()
            return result

    def calibrate(self) -> tuple[bool, str]:
        """Recalibrate on the next Feedback (refused while armed)."""
        with self.lock:
            return self.core.request_calibration()

    def zero(self) -> None:
        """Safe state: disarm and put a zero Command on the wire (never raises)."""
        with self.lock:
            self.core.enable(False, time.monotonic())
            self._send_command()

    def fault(self, kind: Fault, reason: str) -> None:
        """Latch a fault from outside the link (the rig process: its ROS face went silent);
        the zero Command goes out at once, then ``error`` hears of it."""
        with self.lock:
            self.core.fault(kind, reason)
            self._send_command()
        self._report_faults()

    def report(self) -> dict[str, object]:
        """Core, loop and transport counters for diagnostics."""
        with self.lock:
            out = {**self.core.report(), **self.stats.as_dict(),
                   'sample_rate_hz': _rate(self.sample_times),
                   'round_trip_p50_ms': percentile_ms(self.round_trips, 50),
                   'round_trip_p99_ms': percentile_ms(self.round_trips, 99),
                   'round_trip_count': len(self.round_trips)}
            if self.link is not None:
                out.update({f'link_{k}': v for k, v in self.link.counters().items()})
            return out

    # --- the thread ------------------------------------------------------------------------
    def _run(self, rt_priority: int, mlock: bool) -> None:
        self._realtime(rt_priority, mlock)
        with self.lock:
            self.core.gaps = Gaps()  # measured from activation on, not across the idle gap
        try:
            next_t = time.monotonic()
            while not self._stop.is_set():
                next_t += self.dt
                self._receive_until(next_t)
                now = time.monotonic()
                late = now - next_t
                self.stats.cycles += 1
                self.stats.late_max_s = max(self.stats.late_max_s, late)
                if late > self.dt:
                    self.stats.overruns += 1
                    next_t = now  # restart the grid rather than bursting to catch up
                self._housekeeping(now)
        finally:
            self.zero()

    def _realtime(self, rt_priority: int, mlock: bool) -> None:
        for wanted, action in ((rt_priority > 0, lambda: set_realtime(rt_priority)),
                               (mlock, lock_memory)):
            if wanted:
                problem = action()
                if problem:
                    self.rt_warnings.append(problem)
                    self.warn(problem)

    def _receive_until(self, deadline: float) -> None:
        """Receive until ``deadline``; run the time checks the moment a timeout expires."""
        while not self._stop.is_set():
            link = self.link
            with self.lock:
                expiry = self.core.next_expiry() + 1e-5
            now = time.monotonic()
            if now >= expiry and not self._drain(link):
                self._housekeeping(now)  # nothing was waiting either: a real timeout
                continue
            remaining = min(deadline, expiry) - now
            if link is None:
                self._reconnect()
                if remaining > 0:
                    self._stop.wait(min(remaining, self.dt))
                    continue
                return
            try:
                msgs = link.poll(max(0.0, remaining))
            except TransportError as exc:
                self._lost(exc)
                continue
            for msg in msgs:
                if isinstance(msg, Feedback):
                    self._feedback(msg)
            if time.monotonic() >= deadline:
                return

    def _drain(self, link: Transport | None) -> bool:
        """Take what already arrived (after a late wake-up); True if it held a Feedback."""
        if link is None:
            return False
        try:
            msgs = link.poll(0.0)
        except TransportError as exc:
            self._lost(exc)
            return False
        feedback = [m for m in msgs if isinstance(m, Feedback)]
        for msg in feedback:
            self._feedback(msg)
        return bool(feedback)

    def _feedback(self, msg: Feedback) -> None:
        with self.lock:
            now = time.monotonic()
            sample = self.core.on_feedback(msg, now)
            if sample is not None:
                self._sample_at = now
                self.sample_times.append(now)
            if (not self.core.driving and self._sent_driving) or self.core.resend_disable:
                # A fault from this sample, or a device that missed the disable: zero now.
                self._send_command()
        self._report_faults()
        if sample is not None:
            self.on_sample(sample)

    def _housekeeping(self, now: float) -> None:
        with self.lock:
            self.core.check(now)
            changed = self._sent_driving is None or self.core.driving != self._sent_driving
            if changed or now - self._last_tx >= self.core.params.heartbeat_period:
                # Always a Command, never a bare Heartbeat: a device that missed a disable
                # hears ENABLE=0 again within one keep-alive period.
                self._send_command()
        self._report_faults()

    def _report_faults(self) -> None:
        """Each newly latched fault to ``error``, once the zero output for it has been sent."""
        while True:
            try:
                kind, reason = self.core.fault_events.popleft()
            except IndexError:  # drained (possibly by another thread meanwhile)
                return
            self.error(f'fault {kind.value}: {reason}; output zero, disarmed (clear_fault, '
                       'then enable)')

    def _send_command(self) -> None:
        self._send(self.core.next_command())

    def _send(self, msg: Command | Heartbeat) -> None:
        if self.link is None:
            self._sent_driving = False  # nothing reaches the device: its watchdog zeroes it
            return
        try:
            self.link.send(msg)
        except TransportError as exc:
            self.stats.send_errors += 1
            self._lost(exc)
            return
        self._last_tx = time.monotonic()
        if isinstance(msg, Command):
            self._sent_driving = msg.enable

    def _lost(self, exc: Exception) -> None:
        with self.lock:
            self.core.on_link_lost(str(exc))
            if self.link is not None:
                self.link.close()
                self.link = None
            self._sent_driving = False
            self._next_reconnect = time.monotonic() + self.core.params.reconnect_period
        self._report_faults()
        self.warn(f'link lost: {exc}; retrying every {self.core.params.reconnect_period} s')

    def _reconnect(self) -> None:
        now = time.monotonic()
        if now < self._next_reconnect:
            return
        self.stats.reconnect_attempts += 1
        self._next_reconnect = now + self.core.params.reconnect_period
        try:
            link = self.open_link()
        except TransportError:
            return
        with self.lock:
            self.link = link
            self.core.on_link_restored(time.monotonic())
            self.stats.reconnects += 1
            self._sent_driving = None  # the device hears an explicit zero Command at once
        self.warn('link restored; fault stays latched until clear_fault and enable')
