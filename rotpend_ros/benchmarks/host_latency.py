"""How late this host wakes a real-time thread: ``python -m rotpend_ros.benchmarks.host_latency
[--duration S] [--period S] [--threshold S] [--priority P] [--json FILE]`` (``ros2 run
rotpend_ros host_latency``).

One probe process per CPU (pinned to it, SCHED_FIFO ``--priority``, memory locked where the OS
permits) sleeps to absolute deadlines and records every wake-up later than ``--threshold``
(core/measure/host_latency.py): the cyclictest measurement, in Python, so a lab can see before
a run whether its machine can keep the rig's period at all. Prints the latest wake-up and the
counts beyond 1, 3, 6 and 20 ms per CPU. tools/stress.py runs the same probes beside the rig
(:class:`HostProbes`) to tell the host's stalls from the software's gaps.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rotpend_ros.core.host.driver_loop import lock_memory, set_realtime, unlock_memory
from rotpend_ros.core.measure.host_latency import merge, run_probe, Stall, stalled_within
from rotpend_ros.testing.processes import emit_report

DEFAULT_PRIORITY = 99  # above every node, the emulator and the bridge: it measures the host
BINS_MS = (1.0, 3.0, 6.0, 20.0)


def ready_path(out: Path) -> Path:
    """The file a probe writes (its start, CLOCK_MONOTONIC s) once it is measuring."""
    return out.with_suffix('.ready')


def probe_main(cpu: int, duration_s: float, period_s: float, threshold_s: float,
               priority: int, out: Path) -> int:
    """One probe on ``cpu`` until ``duration_s`` or SIGTERM; writes its result to ``out``."""
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    os.sched_setaffinity(0, {cpu})
    # Memory locked before real time, real time left before anything after the loop: locking
    # or finalising a locked interpreter at SCHED_FIFO 99 holds its CPU from every other
    # thread for tens of ms (a rig inside a test faulted stale-encoder as a probe exited).
    problems = [p for p in (lock_memory(), set_realtime(priority) if priority > 0 else '') if p]
    ready_path(out).write_text(f'{time.monotonic():.6f}', encoding='utf-8')
    result = run_probe(period_s, duration_s, threshold_s, stopped=lambda: bool(stop))
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    unlock_memory()
    out.write_text(json.dumps({
        'cpu': cpu, 'cycles': result.cycles, 'late_max_s': result.late_max_s,
        'realtime': not problems, 'problems': problems,
        'stalls': [[s.start, s.end] for s in result.stalls]}), encoding='utf-8')
    return 0


class HostProbes:
    """One probe process per CPU this process may run on; :meth:`stop` returns their
    results."""

    def __init__(self, work: Path, period_s: float = 1e-3, threshold_s: float = 1e-3,
                 priority: int = DEFAULT_PRIORITY, duration_s: float = 1e6) -> None:
        work.mkdir(parents=True, exist_ok=True)
        self.outputs: list[Path] = []
        self.children: list[subprocess.Popen[bytes]] = []
        for cpu in sorted(os.sched_getaffinity(0)):
            out = work / f'host_latency_cpu{cpu}.json'
            out.unlink(missing_ok=True)
            ready_path(out).unlink(missing_ok=True)
            self.outputs.append(out)
            self.children.append(subprocess.Popen(
                [sys.executable, '-m', 'rotpend_ros.benchmarks.host_latency', '--probe-cpu',
                 str(cpu), '--duration', str(duration_s), '--period', str(period_s),
                 '--threshold', str(threshold_s), '--priority', str(priority),
                 '--json', str(out)], start_new_session=True))

    def __enter__(self) -> HostProbes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()  # never leave a probe behind, whatever ended the run

    def wait_ready(self, timeout_s: float = 10.0) -> bool:
        """Wait until every probe is measuring (imports, priority and mlockall done)."""
        deadline = time.monotonic() + timeout_s
        while not all(ready_path(out).exists() for out in self.outputs):
            if time.monotonic() > deadline or any(c.poll() is not None for c in self.children):
                return False
            time.sleep(0.02)
        return True

    def wait(self) -> list[dict[str, Any]]:
        """Wait for the probes to end by themselves; their results."""
        for child in self.children:
            child.wait()
        return self._results()

    def stop(self) -> list[dict[str, Any]]:
        """SIGTERM every probe, wait, and read their results."""
        for child in self.children:
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)
        for child in self.children:
            try:
                child.wait(10.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        return self._results()

    def _results(self) -> list[dict[str, Any]]:
        return [json.loads(out.read_text(encoding='utf-8')) for out in self.outputs
                if out.exists()]


class StallMeter:
    """Host probes over a timed test: how long the host stalled inside a measured interval.

    A latency bound on the wire (a watchdog's zero within its timeout and three samples) is the
    software's promise; on a host that deschedules the whole machine for tens of milliseconds
    no software keeps it, so a test checks the promise against the measured interval less the
    host's stalled time inside it (any CPU's, :func:`merge`).  The probes stop at the first
    question; later questions read the same record.
    """

    def __init__(self, work: Path, ready_timeout_s: float = 10.0) -> None:
        self.probes = HostProbes(work)
        self.ready = self.probes.wait_ready(ready_timeout_s)
        self._merged: list[Stall] | None = None

    def within(self, start: float, end: float) -> float:
        """Stalled time of the host in [start, end] (CLOCK_MONOTONIC s), s."""
        if self._merged is None:
            self._merged = merge(stalls_of(self.probes.stop()))
        return stalled_within(start, end, self._merged)

    def close(self) -> None:
        """Stop the probes (idempotent)."""
        self.probes.stop()


def stalls_of(results: list[dict[str, Any]]) -> list[Stall]:
    """Every probe's stalls, one list."""
    return [Stall(a, b) for r in results for a, b in r['stalls']]


def summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per CPU the latest wake-up and the stalls beyond each bin."""
    out: dict[str, Any] = {'realtime': all(r['realtime'] for r in results), 'cpus': []}
    for r in results:
        lengths = [s.duration for s in stalls_of([r])]
        out['cpus'].append({'cpu': r['cpu'], 'cycles': r['cycles'],
                            'late_max_ms': round(r['late_max_s'] * 1e3, 2),
                            **{f'over_{b:g}ms': sum(d > b * 1e-3 for d in lengths)
                               for b in BINS_MS}})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='host_latency', description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='s')
    parser.add_argument('--period', type=float, default=1e-3, help='wake-up period, s')
    parser.add_argument('--threshold', type=float, default=1e-3,
                        help='a wake-up this late (s) or later is recorded as a stall')
    parser.add_argument('--priority', type=int, default=DEFAULT_PRIORITY,
                        help='SCHED_FIFO priority of the probes (0: normal)')
    parser.add_argument('--json', help='write the report here too')
    parser.add_argument('--probe-cpu', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.period <= 0 or args.threshold <= 0 or args.duration <= 0:
        parser.error('--duration, --period and --threshold must be > 0')
    if args.probe_cpu is not None:
        return probe_main(args.probe_cpu, args.duration, args.period, args.threshold,
                          args.priority, Path(args.json))
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='host_latency-') as work, \
            HostProbes(Path(work), args.period, args.threshold, args.priority,
                       args.duration) as probes:  # Ctrl-C stops the probes too
        results = probes.wait()
    report = {'duration_s': round(time.monotonic() - started, 1), 'period_s': args.period,
              **summary(results)}
    for row in report['cpus']:
        print(f"cpu {row['cpu']}: {row['cycles']} wake-ups, latest {row['late_max_ms']} ms; "
              + ', '.join(f"> {b:g} ms: {row[f'over_{b:g}ms']}" for b in BINS_MS))
    if not report['realtime']:
        print('note: SCHED_FIFO or mlockall refused; the probes ran at normal priority')
    emit_report(report, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
