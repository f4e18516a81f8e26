"""The parent's side of the rig process (core/rig/process.py): start it, watch it, stop
it, and offer driver_node the entry points of :class:`DriverLoop` (``driver.io: process``).

:meth:`RigClient.connect` creates the shared memory (core/host/shm_ring.py), starts
``python -m rotpend_ros.core.rig.process`` with the rig's DriverCore (built and validated here
from the parameters) and LinkSpec pickled on its stdin
and waits, for at most ``connect_timeout`` plus :data:`START_ALLOWANCE`, for its ``ready`` or
``start_failed`` event or its exit: a start that fails raises TransportError with the rig's
reason, never hangs. :meth:`RigClient.start` starts the reader thread: it sleeps on the rig's
eventfd and on a pidfd of the process, hands every sample to ``on_sample`` (as a
:class:`DriverSample`) and every fault to ``error``; and the heartbeat thread, which writes
the heartbeat the rig watches every ``watchdog_timeout / 5`` (at most 10 ms).
A rig process that exits or is killed latches a ``rig_process`` fault here at once (the pidfd
wakes the reader): ``error`` hears of it, :meth:`report` says ``fault``, and the board's own
watchdog zeroes the amplifier. Commands go to the command slot (non-blocking);
enable / clear_fault / calibrate are requests answered by the rig within a period.

With ``driver.control: in_loop`` the controller (core/node_forms.node_controller of the same
values: what controller_node would run) goes to the rig process in the set-up pickle; each
sample's set-point and the law's mode come back in the ring and go to ``on_law``;
:meth:`RigClient.law_enable` and :meth:`RigClient.retune` are the controller's enable and its
parameter changes (validated and built here, pickled to the ``law`` slot).
"""
from __future__ import annotations

import logging
import math
import os
import pickle
import select
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from typing import Any, Callable, Mapping

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.host import shm_ring as ring
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.host.driver import DriverSample
from rotpend_ros.core.host.driver_loop import LoopStats, set_realtime
from rotpend_ros.core.host.faults import DriverCounters
from rotpend_ros.core.rig.in_loop import MODES
from rotpend_ros.core.rig.process import EXIT_CODES
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.link.transport import TransportError

#: seconds a start may take beyond driver.connect_timeout (the interpreter and its imports)
START_ALLOWANCE = 20.0
#: how long a request (enable, clear_fault, calibrate) waits for the rig's answer, s
REQUEST_TIMEOUT = 1.0
#: the fault this side latches when the rig process ends
RIG_FAULT = 'rig_process'
log = logging.getLogger(__name__)


def law_controller(cfg: RigConfig) -> Any:
    """The controller the in-loop law runs: controller_node's (node_forms.node_controller)
    for the same values, enabled as controller_node starts (``controller.autostart``)."""
    from rotpend_ros.core.node_forms import node_controller  # the controllers: in_loop only
    controller = node_controller(cfg)
    controller.enable(cfg.controller().autostart)
    return controller


class RigMirror:
    """What driver_node reads of a DriverCore: the counters (those of the commands it
    forwarded, the rest from the rig's status), the latest sample, and the state (each sample
    carries it, in the ring's order with the fault events)."""

    def __init__(self) -> None:
        self.counters = DriverCounters()
        self.last_sample: DriverSample | None = None
        self.state = 'disarmed'

    def update(self, status: Mapping[str, Any]) -> None:
        """The rig's counters from its status, but the forwarded commands' (counted here)."""
        for name in DriverCounters().as_dict():
            if name in status and not name.startswith('commands_'):
                setattr(self.counters, name, int(status[name]))


class RigClient:
    """Starts, watches and stops one rig process; DriverLoop's entry points.

    Parameters
    ----------
    values : mapping
        The rig's resolved parameter values (RigConfig.resolved_values()).
    on_sample : callable
        Called in the reader thread with every sample of the ring.
    warn, error : callable
        Receive the rig's warnings and each fault's text (the rig's own, and this side's
        when the process ends).
    capacity : int
        Ring records (4096: 4 s at 1 kHz).
    python : str
        Interpreter to run the rig process with.
    on_law : callable or None
        ``on_law(volts, mode)``, in the reader thread after ``on_sample``, with the in-loop
        law's set-point for the sample (V) and its mode (one of in_loop.MODES); only with
        ``driver.control: in_loop``.
    """

    def __init__(self, values: Mapping[str, Any], on_sample: Callable[[DriverSample], None],
                 warn: Callable[[str], None] = log.warning,
                 error: Callable[[str], None] = log.error, capacity: int = 4096,
                 python: str = sys.executable,
                 on_law: Callable[[float, str], None] | None = None) -> None:
        cfg = RigConfig(values)
        self.params: DriverParams = cfg.section(DriverParams, 'driver')
        self.link = LinkSpec.from_params(self.params, cfg.n_dof)
        core = cfg.driver_core(16 if self.link.kind == 'serial' else 8)
        self.voltage_limit = core.voltage_limit
        self.in_loop = self.params.control == 'in_loop'
        controller = law_controller(cfg) if self.in_loop else None
        self.setup = pickle.dumps((core, self.link, float(cfg.dt), controller))
        self.on_sample, self.warn, self.error = on_sample, warn, error
        self.on_law = on_law
        #: the in-loop law's mode as the latest sample carried it ('' without a law)
        self.law_mode = ''
        self.capacity, self.python = capacity, python
        self.core = RigMirror()
        self.mem: ring.RigShm | None = None
        self.popen: subprocess.Popen[bytes] | None = None
        self.reader: ring.RingReader | None = None
        self.rt_warnings: list[str] = []
        self.stderr_tail: deque[str] = deque(maxlen=20)
        self.fault_reason = ''
        self.lock = threading.Lock()
        self._request_lock = threading.RLock()  # a retune holds it over its request
        self._fds: list[int] = []
        self._thread: threading.Thread | None = None
        self._beat_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._commands = 0
        self._request_id = 0
        self._beats = 0
        self._status: dict[str, Any] = {}
        #: CLOCK_MONOTONIC times the process's end was seen and ``error`` had reported it
        self.died_at: float | None = None
        self.reported_at: float | None = None
        self.counts = {'ring_samples': 0, 'ring_events': 0}

    # --- start ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        """Start the rig process and wait until it has calibrated.

        Raises
        ------
        TransportError
            With the rig's reason: bad parameters, a link that cannot open, a board that does
            not answer, a process that exits or does not answer in time.
        """
        self.mem = ring.create(self.capacity)
        self.reader = ring.RingReader(self.mem)
        self.notify_fd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
        self.command_fd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
        self._fds = [self.notify_fd, self.command_fd]
        self.beat()
        self.popen = subprocess.Popen(
            [self.python, '-m', 'rotpend_ros.core.rig.process', '--shm', self.mem.name,
             '--parent-pid', str(os.getpid()), '--notify-fd', str(self.notify_fd),
             '--command-fd', str(self.command_fd)],
            stdin=subprocess.PIPE, stderr=subprocess.PIPE, pass_fds=tuple(self._fds),
            env={**os.environ, 'OPENBLAS_NUM_THREADS': '1'})  # no BLAS threads in the rig
        self.pidfd = os.pidfd_open(self.popen.pid)
        self._fds.append(self.pidfd)
        self._stderr_thread = threading.Thread(target=self._forward_stderr, name='rig-stderr',
                                               daemon=True)
        self._stderr_thread.start()
        try:
            self.popen.stdin.write(self.setup)
            self.popen.stdin.close()
        except BrokenPipeError:
            pass  # it exited already: the wait below says why
        try:
            self._wait_ready(timeout_s + START_ALLOWANCE)
        except TransportError:
            try:
                self.popen.wait(2.0)  # a failed start exits by itself, with its code
            except subprocess.TimeoutExpired:
                pass
            self.close()
            raise

    def _wait_ready(self, within_s: float) -> None:
        deadline = time.monotonic() + within_s
        poller = select.poll()
        poller.register(self.notify_fd, select.POLLIN)
        poller.register(self.pidfd, select.POLLIN)
        while True:
            for record in self._drain():
                if record['kind'] != ring.EVENT:
                    continue
                code, text = int(record['code']), ring.record_text(record)
                if code == ring.EV_READY:
                    return
                if code == ring.EV_START_FAILED:
                    raise TransportError(f'rig process: {text}')
                if code == ring.EV_WARNING:
                    self.rt_warnings.append(text)
                    self.warn(text)
            if self.popen.poll() is not None:
                if not self._drain_pending():
                    raise TransportError(f'rig process exited with code {self.popen.returncode} '
                                         f'before it was ready: {self._last_words()}')
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                raise TransportError(f'rig process not ready within {within_s:.1f} s: '
                                     f'{self._last_words()}')
            poller.poll(min(left, 0.01) * 1e3)
            self.beat()

    def _drain_pending(self) -> bool:
        return self.reader is not None and int(self.mem.header['written'][0]) > self.reader.next

    def _drain(self) -> Any:
        try:
            os.eventfd_read(self.notify_fd)
        except BlockingIOError:
            pass
        return self.reader.read()

    def _forward_stderr(self) -> None:
        for raw in self.popen.stderr:
            line = raw.decode(errors='replace').rstrip()
            self.stderr_tail.append(line)
            print(line, file=sys.stderr, flush=True)

    def _last_words(self) -> str:
        if self.popen is not None and self.popen.poll() is not None:
            time.sleep(0.05)  # the stderr thread takes the last lines
        return ' | '.join(self.stderr_tail) or 'no output'

    def start(self, rt_priority: int = 0, mlock: bool = False) -> None:
        """Start the reader and heartbeat threads (configure, after :meth:`connect`);
        ``rt_priority`` > 0 puts them on SCHED_FIFO (the reader publishes the samples)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(rt_priority,),
                                        name='rig-reader', daemon=True)
        self._thread.start()
        # Its own thread, not the reader's: a publish that blocks (a reliable subscriber that
        # died) must not read as a hung driver_node.
        period = max(0.001, min(0.01, self.params.watchdog_timeout / 5))
        self._beat_thread = threading.Thread(target=self._beat_loop,
                                             args=(period, rt_priority),
                                             name='rig-heartbeat', daemon=True)
        self._beat_thread.start()

    def _beat_loop(self, period_s: float, rt_priority: int) -> None:
        if rt_priority > 0:  # the reader's priority: a starved thread is no hung node
            set_realtime(rt_priority)  # refused: the reader has said so already
        while not self._stop.wait(period_s):
            self.beat()

    # --- the reader thread ---------------------------------------------------------------------
    def beat(self) -> None:
        """The heartbeat the rig watches (armed and silent for the watchdog: it faults)."""
        self._beats += 1
        self.mem.slots['heartbeat'].write(count=self._beats, host_t=time.monotonic())

    def _run(self, rt_priority: int) -> None:
        if rt_priority > 0:
            problem = set_realtime(rt_priority)
            if problem:
                self.rt_warnings.append(problem)
                self.warn(problem)
        poller = select.poll()
        poller.register(self.notify_fd, select.POLLIN)
        poller.register(self.pidfd, select.POLLIN)
        while not self._stop.is_set():
            ready = poller.poll(100)
            for record in self._drain():
                self._take(record)
            if any(fd == self.pidfd for fd, _ in ready) or self.popen.poll() is not None:
                for record in self._drain():
                    self._take(record)
                self._died()
                return

    def _take(self, record: Any) -> None:
        if record['kind'] == ring.SAMPLE:
            n = int(record['n'])
            sample = DriverSample(record['host_t'], record['device_t'],
                                  np.array(record['position'][:n]),
                                  np.array(record['velocity'][:n]),
                                  np.array(record['effort'][:n]))
            self.core.last_sample = sample
            if not self.fault_reason:
                self.core.state = ring.STATES[int(record['code'])]
            self.counts['ring_samples'] += 1
            self.on_sample(sample)
            mode = int(record['mode'])
            if mode:
                self.law_mode = MODES[mode - 1]
                if self.on_law is not None:
                    self.on_law(float(record['command']), self.law_mode)
            return
        self.counts['ring_events'] += 1
        code, text = int(record['code']), ring.record_text(record)
        if code == ring.EV_FAULT:
            self.core.state = 'fault'
            self.error(text)
        elif code == ring.EV_WARNING:
            self.rt_warnings.append(text)
            self.warn(text)

    def _died(self) -> None:
        code = self.popen.wait()
        self.died_at = time.monotonic()
        if self._stop.is_set():
            return  # stopped by close()
        what = EXIT_CODES.get(code, f'killed by {signal.Signals(-code).name}' if code < 0
                              else 'unknown')
        self.core.state = 'fault'
        with self.lock:
            self.fault_reason = (f'{RIG_FAULT}: the rig process exited with code {code} ({what});'
                                 " no link until cleanup and configure; the board's watchdog "
                                 'zeroes the amplifier')
        self.error(f'fault {self.fault_reason}')
        self.reported_at = time.monotonic()

    # --- entry points (any thread) -------------------------------------------------------------
    @property
    def running(self) -> bool:
        return (self.popen is not None and self.popen.poll() is None and
                self._thread is not None and self._thread.is_alive())

    def command(self, volts: float) -> float:
        """Put ``volts`` in the command slot and wake the rig; returns the volts it will
        accept (0 for NaN/inf, clamped to the voltage limit; the rig checks them again)."""
        counters = self.core.counters
        counters.commands_received += 1
        if not math.isfinite(volts):
            counters.commands_rejected += 1
            accepted = 0.0
        else:
            accepted = max(-self.voltage_limit, min(self.voltage_limit, volts))
            if accepted != volts:
                counters.commands_clamped += 1
        with self.lock:
            if self.mem is None:
                return accepted
            self._commands += 1
            self.mem.slots['command'].write(count=self._commands, volts=volts,
                                            host_t=time.monotonic())
        ring.notify(self.command_fd)
        return accepted

    def arm_rate(self) -> float:
        """Arm rate of the latest sample, rad/s (0 before the first)."""
        sample = self.core.last_sample
        return 0.0 if sample is None else float(sample.velocity[0])

    def request(self, op: int) -> tuple[bool, str]:
        """Ask the rig (an ``OP_*``) and wait for its answer, at most REQUEST_TIMEOUT."""
        with self._request_lock:
            if not self.running or self.mem is None:
                return False, self.fault_reason or 'rig process not running'
            self._request_id += 1
            rid = self._request_id
            self.mem.slots['request'].write(id=rid, op=op)
            ring.notify(self.command_fd)
            deadline = time.monotonic() + REQUEST_TIMEOUT
            while time.monotonic() < deadline:
                reply = self.mem.slots['reply'].read()
                if reply is not None and int(reply['id']) == rid:
                    return bool(reply['ok']), ring.record_text(reply)
                time.sleep(0.0005)
            return False, f'the rig process did not answer within {REQUEST_TIMEOUT} s'

    def enable(self, on: bool) -> tuple[bool, str]:
        """Arm or disarm (the rig's answer)."""
        return self.request(ring.OP_ENABLE if on else ring.OP_DISABLE)

    def clear_fault(self) -> tuple[bool, str]:
        """Clear the rig's latched faults (refused once the rig process has ended)."""
        if self.fault_reason:
            return False, f'{self.fault_reason}: cleanup and configure start it again'
        return self.request(ring.OP_CLEAR_FAULT)

    def calibrate(self) -> tuple[bool, str]:
        """Recalibrate on the next device frame (the rig's answer)."""
        return self.request(ring.OP_CALIBRATE)

    def law_enable(self, on: bool) -> tuple[bool, str]:
        """The in-loop law's enable (swing-up) or disable (idle): the rig's answer."""
        if not self.in_loop:
            return False, 'no control law in the rig process (driver.control topic)'
        return self.request(ring.OP_LAW_ENABLE if on else ring.OP_LAW_DISABLE)

    def retune(self, controller: Any) -> tuple[bool, str]:
        """Give the in-loop law the gains and laws of ``controller`` (built from validated
        parameters: :func:`law_controller`), its running state kept; the rig's answer."""
        if not self.in_loop:
            return False, 'no control law in the rig process (driver.control topic)'
        with self._request_lock:
            if self.mem is None:
                return False, 'rig process not running'
            ring.write_law(self.mem.slots['law'], pickle.dumps(controller))
            return self.request(ring.OP_LAW_RETUNE)

    def zero(self) -> None:
        """Disarm: the rig puts a zero Command on the wire (never raises)."""
        if self.running:
            self.request(ring.OP_DISABLE)

    @property
    def status(self) -> dict[str, Any]:
        """The rig's last status (its loop's and its own counters)."""
        if self.mem is not None:
            fresh = ring.read_status(self.mem.slots['status'])
            if fresh is not None:
                self._status = fresh
                self.core.update(fresh)
        return self._status

    @property
    def stats(self) -> LoopStats:
        """The rig's loop timing counters, as the thread mode's."""
        status = self.status
        return LoopStats(**{k: status.get(k, 0) for k in LoopStats().as_dict()})

    def report(self) -> dict[str, Any]:
        """The rig's counters, the ring's, and this side's fault when the process ended."""
        out: dict[str, Any] = {'state': 'starting', **self.status, 'io': 'process',
                               **self.counts}
        if self.reader is not None:
            out['ring_lost'] = self.reader.lost
        for key in ('commands_received', 'commands_rejected', 'commands_clamped'):
            out[f'forwarded_{key}'] = getattr(self.core.counters, key)
        out['rig_alive'] = self.popen is not None and self.popen.poll() is None
        with self.lock:
            if self.fault_reason:
                out['state'] = 'fault'
                out['fault_reason'] = self.fault_reason
                out['rig_end_seen_at_s'] = f'{self.died_at:.6f}'
                if self.reported_at is not None:
                    out['rig_end_reported_at_s'] = f'{self.reported_at:.6f}'
        return out

    # --- stop -----------------------------------------------------------------------------------
    def close(self, grace_s: float = 3.0) -> None:
        """Zero output, SIGTERM the rig (it zeroes and closes the link), SIGKILL after
        ``grace_s``; unmap the shared memory. Idempotent."""
        self.zero()
        self._stop.set()
        popen = self.popen
        if popen is not None and popen.poll() is None:
            popen.send_signal(signal.SIGTERM)
            try:
                popen.wait(grace_s)
            except subprocess.TimeoutExpired:
                popen.kill()
                popen.wait()
        for thread in (self._thread, self._beat_thread):
            if thread is not None:
                thread.join()
        self._thread = self._beat_thread = None
        with self.lock:
            if self.mem is not None and self.reader is not None:
                for record in self.reader.read():
                    if record['kind'] == ring.EVENT and int(record['code']) == ring.EV_FAULT:
                        self.error(ring.record_text(record))
            for fd in self._fds:
                os.close(fd)
            self._fds = []
            if self.mem is not None:
                self._status = self.status
                self.mem.close()
                self.mem = None
        if popen is not None and popen.stderr is not None:
            self._stderr_thread.join(2.0)  # EOF: the process has exited
            popen.stderr.close()
