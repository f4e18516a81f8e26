"""`make bench-live`: the rig's loop with and without the live view beside it, and live's CPU.

simulator_node + controller_node in real time (the controller enabled after a reset, as in
`make bench`), measured by bench.py's observer and figures (samples on time from the
joint_states stamps, round trips, CPU per process from /proc) in rows one after the other:

* ``sim``: the rig alone;
* ``sim+live``: live_node beside it, no viewer connected;
* ``sim+live+viewer``: one Foxglove viewer (testing/foxglove_client.py, in this process)
  subscribed to every channel, the rate it receives joint_states at from their stamps;
* ``sim+live+viewer+stuck``: the same and a second viewer that never reads.

Prints the table, writes JSON (``--out``) and, with ``--results``, the page bench_live.md.
Nothing is asserted: ratios measured in one run on a shared machine.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rotpend_ros.benchmarks.bench import Paths, inner_figures
from rotpend_ros.core.messages.msgdef import header_stamp_ns
from rotpend_ros.results import publish

#: the rows, in the order they run: (name, live beside the rig, reading viewers, stuck ones)
ROWS = (('sim', False, 0, 0), ('sim+live', True, 0, 0), ('sim+live+viewer', True, 1, 0),
        ('sim+live+viewer+stuck', True, 1, 1))
CHANNELS = ['/joint_states', '/motor_command', '/controller/mode', '/diagnostics', '/tf',
            '/robot_description']


class LivePaths(Paths):
    """bench.py's process paths, with live_node and viewers beside the simulated rig."""

    def row(self, rate: float, live: bool, readers: int, stuck: int) -> dict[str, Any]:
        """One row: the rig (and live, and its viewers) observed over the window."""
        from rotpend_ros.testing.foxglove_client import FoxgloveViewer
        from rotpend_ros.testing.processes import wait_for
        params = [f'timing.sample_rate_hz:={rate}', 'controller.autostart:=false']
        viewers: list[Any] = []
        marks: dict[str, int] = {}

        def start(env: dict[str, str]) -> dict[str, Any]:
            procs = {n: self._node(n, env, params) for n in ('simulator_node', 'controller_node')}
            if live:
                procs['live'] = self._node('live', env, params + ['live.port:=0'])
            return procs

        def arm(rec: Any) -> None:
            rec.wait_for(lambda r: len(r.data.command) > 10, 30.0, 'commands flowing')
            if live:
                log = self.log_dir / 'live.log'
                found = wait_for(lambda: re.search(r'Foxglove WebSocket on (ws://[\d.]+:\d+)',
                                                   log.read_text(errors='replace')), 30.0)
                if not found:
                    raise RuntimeError('live did not start: ' + log.read_text()[-2000:])
                for _ in range(readers):
                    viewers.append(FoxgloveViewer(found.group(1)))
                    viewers[-1].subscribe(CHANNELS)
                for _ in range(stuck):
                    viewers.append(FoxgloveViewer(found.group(1), read=False))
                    viewers[-1].subscribe(CHANNELS)
            rec.reset_simulator()
            rec.enable_controller(True)
            marks['t0'] = time.monotonic_ns()

        try:
            out = self._run(start, arm, rate)
        finally:
            for viewer in viewers:
                viewer.close()
        out = inner_figures(out, 'simulator_node', 'samples')
        t0, t1 = out['window']
        reading = [v for v in viewers if v.reads]
        if reading:
            stamps = np.unique([header_stamp_ns(m.payload) for m in
                                reading[0].received('/joint_states')
                                if t0 <= m.rx <= t1]) * 1e-9
            if len(stamps) > 1:
                span = stamps[-1] - stamps[0]
                out['viewer_rate_hz'] = round((len(stamps) - 1) / span, 2)
                out['viewer_missing_percent'] = max(0.0, round(
                    100.0 * (1.0 - len(stamps) / (span * rate + 1.0)), 2))
        return out


def _ms(value: float | None) -> str:
    return '-' if value is None else f'{value:.3f}'


def table(results: dict[str, Any]) -> str:
    """The human table, printed and returned."""
    lines = [f"rotpend_ros bench-live ({'quick' if results['quick'] else 'full'}), "
             f"{results['window_s']:g} s windows at {results['rate_hz']:g} Hz, load average "
             f"{results['load_average']} on {os.cpu_count()} cores"]
    head = ['row', 'node Hz', 'seen Hz', 'miss %', 'late %', 'jit99 ms', 'rtt50 ms',
            'rtt99 ms', 'seen rtt 50/99', 'viewer Hz', 'viewer miss %', 'CPU % sim/ctl/live']
    lines.append(' '.join(f'{h:>10s}' if 0 < i < 9 else f'{h:22s}' if i == 0 else f'{h:>14s}'
                          for i, h in enumerate(head)))
    for key, r in results['rows'].items():
        if 'error' in r:
            lines.append(f'{key}: not measured: {r["error"]}')
            continue
        inner, seen, cpu = r.get('inner_round_trip', {}), r.get('observed_round_trip', {}), \
            r['cpu_percent']
        cells = [key, r.get('source_rate_hz'), r.get('achieved_rate_hz'),
                 r.get('missing_percent'), r.get('late_percent'), r.get('period_jitter_p99_ms'),
                 _ms(inner.get('p50_ms')), _ms(inner.get('p99_ms')),
                 f"{seen.get('p50_ms')}/{seen.get('p99_ms')}", r.get('viewer_rate_hz', '-'),
                 r.get('viewer_missing_percent', '-'),
                 '/'.join(f"{cpu.get(n, '-')}" for n in ('simulator_node', 'controller_node',
                                                         'live'))]
        lines.append(' '.join(f'{c!s:>10s}' if 0 < i < 9 else f'{c!s:22s}' if i == 0
                              else f'{c!s:>14s}' for i, c in enumerate(cells)))
    text = '\n'.join(lines) + '\n'
    print(text, end='')
    return text


def main(argv: list[str] | None = None) -> int:
    """Run the rows, print the table, write the JSON (and the results page)."""
    ap = argparse.ArgumentParser(prog='bench_live', description=__doc__.splitlines()[0])
    ap.add_argument('--install', type=Path, default=Path('.ws/install'),
                    help='colcon install base containing rotpend_ros')
    ap.add_argument('--quick', action='store_true', help='3 s windows instead of 20 s')
    ap.add_argument('--rate', type=float, default=500.0, help='sample rate, Hz')
    ap.add_argument('--plant', default='furuta', help='rig (config/<plant>.yaml)')
    ap.add_argument('--out', type=Path, default=Path('out/bench_live.json'))
    ap.add_argument('--results', type=Path, help='also write the page bench_live.md (and its '
                    'JSON) into this directory (make bench-live: doc/results)')
    a = ap.parse_args(argv)
    install = a.install.resolve()
    if not (install / 'rotpend_ros').is_dir():
        print(f'bench_live: no rotpend_ros install under {install} (run `make build` or pass '
              '--install)', file=sys.stderr)
        return 1
    window = 3.0 if a.quick else 20.0
    results: dict[str, Any] = {'quick': a.quick, 'rate_hz': a.rate, 'window_s': window,
                               'load_average': [round(v, 2) for v in os.getloadavg()],
                               'rows': {}}
    with tempfile.TemporaryDirectory(prefix='rotpend_bench_live_') as tmp:
        paths = LivePaths(install, a.plant, window, Path(tmp))
        for name, live, readers, stuck in ROWS:
            try:
                row = paths.row(a.rate, live, readers, stuck)
            except (TimeoutError, RuntimeError, OSError) as err:  # one row failing
                print(f'bench_live: {name}: {err}', file=sys.stderr)
                row = {'error': str(err)}
            row.pop('round_trips_ms', None)
            results['rows'][name] = row
    results['load_average_after'] = [round(v, 2) for v in os.getloadavg()]
    text = table(results)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1))
    if a.results:
        page = publish(a.results, 'bench_live', 'The loop beside the live view (make bench-live)',
                       'bench_live ' + ' '.join(argv if argv is not None else sys.argv[1:]),
                       results, text)
        print(f'results page {page}')
    print(f'figures written to {a.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
