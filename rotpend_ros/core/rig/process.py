"""The rig process: the link to a board and every rule its motor's safety depends on, outside
the ROS interpreter (``python -m rotpend_ros.core.rig.process``, started by
:class:`rotpend_ros.core.rig.client.RigClient`).

It imports no rclpy. It runs core/host/driver_loop.py's :class:`DriverLoop` as it is (framing,
calibration, unwrap and continuity, velocity estimate, command watchdog, stale encoder, arm
limit, stall, keep-alive, repeated disable, fault latching, zero on exit) and exchanges with its
parent only through shared memory (core/host/shm_ring.py) and two eventfds, none of which can
make it wait for the parent:

* each sample and each fault or warning goes into the ring, then one write to the ``notify``
  eventfd (non-blocking) wakes the parent;
* the parent's commands and requests arrive in the ``command`` and ``request`` slots; a write
  to the ``command`` eventfd wakes this process's command thread, which hands them to the loop
  (a set-point is sent the moment it arrives, as in the thread mode);
* with ``driver.control: in_loop`` the configured controller's law (core/rig/in_loop.py) runs
  in the I/O thread on each sample and its set-point goes on the wire in the same period; the
  ring's sample carries the set-point and the law's mode (driver_node's telemetry), and
  requests enable or disable the law or give it new gains (the ``law`` slot);
* the main thread supervises on absolute deadlines (clock_nanosleep, TIMER_ABSTIME): the
  parent's heartbeat (armed and silent for ``driver.watchdog_timeout`` less one supervisor
  period: fault, zero output),
  the parent's existence (PR_SET_PDEATHSIG SIGTERM and ``os.getppid()``: gone means zero and
  exit), the I/O thread, and the status slot (the counters, five times a second).

Start-up: SCHED_FIFO (``driver.rt_priority``, 40 when it is 0), mlockall and a frozen, disabled
garbage collector are tried before the threads start; whatever is not permitted is named in one
warning line. The parameters arrive validated: the parent pickles the DriverCore and LinkSpec it
built from them (this process imports no schema, no controller, no scipy: 27 MB resident, not
340). The in-loop law arrives pickled beside them; its modules (the controllers, scipy, numba
for the compiled kernels) come with it, and the kernels are loaded before the loop starts:
doc/hardware.md gives the resident size and the start time that costs. A start that fails (a
set-up it cannot read, a port that cannot be opened, a board that does not answer within
``driver.connect_timeout``) writes a ``start_failed`` event with its reason, prints it on
stderr and exits non-zero. Exit codes: :data:`EXIT_CODES`.
"""
from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import gc
import os
import pickle
import select
import signal
import sys
import threading
import time
from typing import Any

from rotpend_ros.core.host import shm_ring as ring
from rotpend_ros.core.host.driver import DriverCore, DriverSample
from rotpend_ros.core.host.driver_loop import DriverLoop, lock_memory, set_realtime
from rotpend_ros.core.host.faults import Fault
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.link.transport import TransportError
from rotpend_ros.core.rig.in_loop import InLoopLaw

#: the rig's SCHED_FIFO priority when driver.rt_priority is 0
DEFAULT_PRIORITY = 40
EXIT_OK, EXIT_CONFIG, EXIT_LINK, EXIT_PARENT, EXIT_IO = 0, 2, 3, 4, 5
EXIT_CODES = {EXIT_OK: 'stopped', EXIT_CONFIG: 'bad parameters or shared memory',
              EXIT_LINK: 'the link did not start', EXIT_PARENT: 'the parent is gone',
              EXIT_IO: 'the I/O thread ended'}
PR_SET_PDEATHSIG = 1
CLOCK_MONOTONIC, TIMER_ABSTIME = 1, 1
STATUS_PERIOD = 0.2
THREAD_STACK = 512 * 1024
_LIBC = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


def sleep_until(deadline: float) -> None:
    """Sleep to the absolute CLOCK_MONOTONIC time ``deadline`` (s, time.monotonic's clock);
    a signal ends the sleep early (the caller looks at why)."""
    sec = int(deadline)
    _LIBC.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME,
                          ctypes.byref(_Timespec(sec, int((deadline - sec) * 1e9))), None)


def die_with_parent(parent_pid: int) -> bool:
    """SIGTERM to this process when its parent thread exits (prctl); False if the parent is
    already gone."""
    _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    return os.getppid() == parent_pid


def go_realtime(priority: int) -> str:
    """SCHED_FIFO for the process, mlockall, a frozen and disabled gc; '' or one line naming
    what was not permitted."""
    problems = [p for p in (set_realtime(priority), lock_memory()) if p]
    gc.collect()
    gc.freeze()  # what exists now is never scanned; nothing the loop makes is collected
    gc.disable()
    if problems:
        return 'rig process: ' + '; '.join(problems) + ' (running without them)'
    return ''


class RigRunner:
    """The running rig: loop, ring, slots and the threads that serve them.

    Parameters
    ----------
    mem : RigShm
        The attached segment.
    core : DriverCore
        The safety logic, built and validated by the parent from the rig's parameters.
    link : LinkSpec
        The link to open.
    dt : float
        Sample period, s.
    notify_fd, command_fd : int
        eventfds: to wake the parent, to be woken by it.
    parent_pid : int
        The process that started this one.
    law : InLoopLaw or None
        The in-loop law (driver.control in_loop), None for set-points from the parent.
    """

    def __init__(self, mem: ring.RigShm, core: DriverCore, link: LinkSpec, dt: float,
                 notify_fd: int, command_fd: int, parent_pid: int,
                 law: InLoopLaw | None = None) -> None:
        self.mem, self.link, self.law = mem, link, law
        self.notify_fd, self.command_fd, self.parent_pid = notify_fd, command_fd, parent_pid
        self.writer = ring.RingWriter(mem)
        self.ring_lock = threading.Lock()  # the ring's one producer: I/O and command threads
        self.params: DriverParams = core.params
        self.loop = DriverLoop(core, link.open, dt, self.on_sample, warn=self.warn,
                               error=self.on_fault)
        self.stop = threading.Event()
        self.exit_code = EXIT_OK
        self.why = ''
        self.rt_warning = ''
        self.counters = {'commands_taken': 0, 'requests_served': 0, 'heartbeat_faults': 0,
                         'supervise_cycles': 0, 'supervise_overruns': 0,
                         'commands_refused_in_loop': 0}
        self.supervise_late_max = 0.0
        #: the supervisor's period, s
        self.supervise_period = max(0.001, min(0.005, self.params.watchdog_timeout / 10))
        self.heartbeat_age_max = 0.0
        self._command_count = 0
        self._request_id = 0
        self._request_seq = 0

    # --- ring ------------------------------------------------------------------------------
    def event(self, code: int, text: str) -> None:
        with self.ring_lock:
            self.writer.event(code, text, time.monotonic())
        ring.notify(self.notify_fd)

    def on_sample(self, sample: DriverSample) -> None:
        """Into the ring; with the in-loop law, its set-point for the sample first (on the
        wire in this period, feeding the command watchdog as a controller's commands do)."""
        state = self.loop.core.state
        command, mode = 0.0, 0
        if self.law is not None:
            command = self.loop.command(self.law.step(sample.position, sample.velocity,
                                                      sample.device_t, state))
            mode = self.law.mode_code()
        with self.ring_lock:
            self.writer.sample(sample.host_t, sample.device_t, sample.position, sample.velocity,
                               sample.effort, ring.STATES.index(state), command, mode)
        ring.notify(self.notify_fd)

    def warn(self, text: str) -> None:
        print(f'[rig_process] {text}', file=sys.stderr, flush=True)
        self.event(ring.EV_WARNING, text)

    def on_fault(self, text: str) -> None:
        print(f'[rig_process] {text}', file=sys.stderr, flush=True)
        self.event(ring.EV_FAULT, text)

    # --- start ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Connect and calibrate (TransportError), go real time, start the threads."""
        # Real time first: mlockall faults every page in (tens of ms), which must not fall
        # between the calibration and the loop's first period.
        self.rt_warning = go_realtime(self.params.rt_priority or DEFAULT_PRIORITY)
        if self.rt_warning:
            self.loop.rt_warnings.append(self.rt_warning)
            self.warn(self.rt_warning)
        self.loop.connect(self.params.connect_timeout)
        # Small stacks: under mlockall(MCL_FUTURE) each thread's whole stack is resident and
        # locked, and a process's exit unlocks page by page (what a SIGKILL costs to be seen).
        threading.stack_size(THREAD_STACK)
        self.loop.start(0, False)  # the threads inherit the process's policy and lock
        threading.Thread(target=self._serve_commands, name='rig-commands', daemon=True).start()
        sample = self.loop.core.last_sample
        where = ', '.join(f'{pos:.4f}' for pos in sample.position) if sample is not None else ''
        self.event(ring.EV_READY, f'calibrated on {self.link.name} ({where} rad); pid '
                                  f'{os.getpid()}')

    # --- the command thread ------------------------------------------------------------------
    def _serve_commands(self) -> None:
        poller = select.poll()
        poller.register(self.command_fd, select.POLLIN)
        while not self.stop.is_set():
            if poller.poll(50):
                try:
                    os.eventfd_read(self.command_fd)
                except BlockingIOError:
                    pass
            self.take_command()
            self.take_request()

    def take_command(self) -> None:
        """The latest command, if it is one this process has not taken yet."""
        copy = self.mem.slots['command'].read()
        if copy is None or int(copy['count']) == self._command_count:
            return
        self._command_count = int(copy['count'])
        if self.law is not None:  # the law commands this rig
            self.counters['commands_refused_in_loop'] += 1
            return
        self.counters['commands_taken'] += 1
        self.loop.command(float(copy['volts']))

    def take_request(self) -> None:
        """A new enable / disable / clear_fault / calibrate: done, and answered."""
        slot = self.mem.slots['request']
        if slot.seq == self._request_seq:
            return  # nothing written since the last one (a peek, not a copy)
        copy = slot.read()
        if copy is None or int(copy['id']) == self._request_id:
            return
        self._request_seq = int(copy['seq'])
        self._request_id = int(copy['id'])
        op = int(copy['op'])
        if op == ring.OP_ENABLE:
            ok, text = self.loop.enable(True)
        elif op == ring.OP_DISABLE:
            ok, text = self.loop.enable(False)
        elif op == ring.OP_CLEAR_FAULT:
            ok, text = self.loop.clear_fault()
        elif op == ring.OP_CALIBRATE:
            ok, text = self.loop.calibrate()
        elif op in (ring.OP_LAW_ENABLE, ring.OP_LAW_DISABLE, ring.OP_LAW_RETUNE):
            ok, text = self.law_request(op)
        else:
            ok, text = False, f'unknown request {op}'
        self.counters['requests_served'] += 1
        self.mem.slots['reply'].write(id=self._request_id, ok=int(ok),
                                      text=text.encode()[:ring.TEXT_BYTES])

    def law_request(self, op: int) -> tuple[bool, str]:
        """The in-loop law's enable, disable or new gains (the controller in the law slot)."""
        if self.law is None:
            return False, 'no control law in this rig process (driver.control topic)'
        if op == ring.OP_LAW_RETUNE:
            data = ring.read_law(self.mem.slots['law'])
            try:
                new = pickle.loads(data) if data else None  # the parent: a trusted stream
            except (pickle.UnpicklingError, EOFError, TypeError, ValueError,
                    AttributeError) as err:
                return False, f'unreadable controller: {err}'
            if new is None or type(new) is not type(self.law.controller):
                return False, f'no controller of type {type(self.law.controller).__name__} ' \
                              'in the law slot'
            self.law.retune(new)
            return True, f'gains set (mode {self.law.mode})'
        return True, f'mode {self.law.enable(op == ring.OP_LAW_ENABLE)}'

    # --- the main thread ---------------------------------------------------------------------
    def supervise(self) -> None:
        """Until stopped: the parent, its heartbeat, the I/O thread and the status, on
        absolute deadlines."""
        period = self.supervise_period
        next_t, next_status = time.monotonic(), 0.0
        while not self.stop.is_set():
            next_t += period
            sleep_until(next_t)
            now = time.monotonic()
            late = now - next_t
            self.counters['supervise_cycles'] += 1
            self.supervise_late_max = max(self.supervise_late_max, late)
            if late > period:
                self.counters['supervise_overruns'] += 1
                next_t = now
            if self.stop.is_set():
                break
            if os.getppid() != self.parent_pid:
                self.end(EXIT_PARENT, f'parent {self.parent_pid} is gone')
                break
            if not self.loop.running:
                self.end(EXIT_IO, 'the I/O thread ended')
                break
            self.check_heartbeat(now)
            if now >= next_status:
                next_status = now + STATUS_PERIOD
                ring.write_status(self.mem.slots['status'], self.report())

    def check_heartbeat(self, now: float) -> None:
        """Armed and the parent silent for the watchdog timeout less one supervisor period
        (so the zero is out within the timeout of the parent's last beat): fault, zero."""
        beat = self.mem.slots['heartbeat'].read()
        if beat is None:
            return
        age = now - float(beat['host_t'])
        self.heartbeat_age_max = max(self.heartbeat_age_max, age)
        timeout = self.params.watchdog_timeout
        if age > timeout - self.supervise_period and self.loop.core.driving:
            self.counters['heartbeat_faults'] += 1
            self.loop.fault(Fault.COMMAND_WATCHDOG, f'driver_node silent for {age:.3f} s (its '
                                                    f'heartbeat; timeout {timeout} s)')

    def end(self, code: int, why: str) -> None:
        """Stop the supervisor with an exit code and its reason."""
        if not self.stop.is_set():
            self.exit_code, self.why = code, why
        self.stop.set()

    def report(self) -> dict[str, Any]:
        """The loop's counters and this process's own."""
        out = self.loop.report()
        if self.law is not None:
            out.update(self.law.report())
        times = os.times()
        out.update({f'rig_{k}': v for k, v in self.counters.items()})
        out.update({'rig_pid': os.getpid(), 'rig_cpu_s': round(times.user + times.system, 4),
                    'rig_supervise_late_max_s': self.supervise_late_max,
                    'rig_heartbeat_age_max_s': self.heartbeat_age_max,
                    'rig_ring_written': self.writer.written,
                    'rig_rt_warning': self.rt_warning, 'rig_gc_enabled': gc.isenabled(),
                    'rig_imports_rclpy': 'rclpy' in sys.modules})
        return out

    def close(self) -> None:
        """Zero on the wire, stop the threads, close the link; the last status and event."""
        self.stop.set()
        self.loop.close()
        ring.write_status(self.mem.slots['status'], self.report())
        self.event(ring.EV_STOPPED, f'output zero, link closed: {self.why or "stopped"}')


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='rig_process', description=__doc__.split('\n')[0])
    parser.add_argument('--shm', required=True, help='shared memory segment the parent made')
    parser.add_argument('--parent-pid', type=int, required=True)
    parser.add_argument('--notify-fd', type=int, required=True, help='eventfd to the parent')
    parser.add_argument('--command-fd', type=int, required=True,
                        help='eventfd the parent writes after each command or request')
    return parser.parse_args(argv)


def read_setup(stream: Any) -> tuple[DriverCore, LinkSpec, float, Any]:
    """The parent's pickle of (DriverCore, LinkSpec, dt, controller or None): the
    parameters it validated, so this process imports neither the schema nor, with no
    controller (driver.control topic), the controllers (tens of MB of scipy, 2 s).
    ValueError if it is something else."""
    try:
        core, link, dt, controller = pickle.load(stream)  # the parent: a trusted stream
    except (pickle.UnpicklingError, EOFError, TypeError, ValueError, AttributeError,
            ImportError) as err:
        raise ValueError(f'unreadable set-up from the parent: {err}') from err
    if controller is not None and not callable(getattr(controller, 'update', None)):
        raise ValueError(f'set-up controller {type(controller)} has no update(x, dt)')
    if not (isinstance(core, DriverCore) and isinstance(link, LinkSpec)
            and isinstance(dt, float) and dt > 0):
        raise ValueError(f'set-up is not (DriverCore, LinkSpec, dt > 0): {type(core)}, '
                         f'{type(link)}, {dt!r}')
    return core, link, dt, controller


def warm_law(law: InLoopLaw) -> None:
    """Load the compiled kernels now (numba's cache), not on the first sample."""
    from rotpend_ros.core.compiled import kernels  # imported by the law's unpickling already
    kernels.warm_up()


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the rig until SIGTERM / SIGINT or until its parent goes."""
    args = parse_args(argv)
    sys.setswitchinterval(0.0005)  # a thread woken for a sample or a signal waits less
    if not die_with_parent(args.parent_pid):
        print(f'[rig_process] start failed: parent {args.parent_pid} is gone', file=sys.stderr)
        return EXIT_PARENT
    try:
        mem = ring.attach(args.shm)
    except (OSError, ValueError) as err:
        print(f'[rig_process] start failed: shared memory: {err}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    rig: RigRunner | None = None
    started = False
    try:
        try:
            core, link, dt, controller = read_setup(sys.stdin.buffer)
            law = None if controller is None else InLoopLaw(controller, dt)
            if law is not None:
                warm_law(law)
            rig = RigRunner(mem, core, link, dt, args.notify_fd, args.command_fd,
                            args.parent_pid, law)
        except (ValueError, OSError) as err:
            return _start_failed(mem, args.notify_fd, EXIT_CONFIG, f'parameters: {err}')

        def on_signal(signum: int, frame: object) -> None:
            rig.loop.zero()  # at once: the supervisor may be asleep for a few ms
            rig.end(EXIT_OK, f'signal {signal.Signals(signum).name}')
        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        try:
            rig.start()
        except TransportError as err:
            rig.loop.close()
            return _start_failed(mem, args.notify_fd, EXIT_LINK,
                                 f'link {rig.link.name}: {err}')
        started = True
        rig.supervise()
        return rig.exit_code
    finally:
        if rig is not None and started:
            rig.close()
            print(f'[rig_process] {EXIT_CODES[rig.exit_code]}: {rig.why or "stopped"}; output '
                  'zero', file=sys.stderr, flush=True)
        mem.close()


def _start_failed(mem: ring.RigShm, notify_fd: int, code: int, reason: str) -> int:
    ring.RingWriter(mem).event(ring.EV_START_FAILED, reason, time.monotonic())
    ring.notify(notify_fd)
    print(f'[rig_process] start failed: {reason}', file=sys.stderr, flush=True)
    return code


def exit_now(code: int) -> None:
    """End the process with ``code`` once main() zeroed the output, closed the link and the
    shared memory: no interpreter finalisation after that (one rig process in 20 SIGKILLs of
    its parent zeroed, then hung in its exit on a futex with no other thread left)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed pipe: nothing left to say there
    os._exit(code)


if __name__ == '__main__':
    exit_now(main())
