"""`bench_rigs_per_host`: how many simulated rigs one host holds in real time.

For N = 1, 2, 4, 8 ... (``--max``): N rigs, each simulator_node + controller_node in its own
namespace (/rig0 ... /rigN-1, one DDS domain), in one of two modes (``--mode``, default both in
one run): ``processes``, a process per node (sim.launch.py rigs:=N), and ``one_process``, every
rig in one rigs_node process with one executor and one DDS participant (sim.launch.py rigs:=N
one_process:=true). The controllers are enabled after a reset; then one observer
(testing/observer.Recorder: every rig's namespace, deep best-effort queues) records every rig's
topics over the window. Per N, from each simulator_node's own diagnostics: the worst rig's
samples on time (the smaller of: samples not published late in a catch-up after a late tick,
and commands received per sample), its round trip p50 / p99 (sample out to command in, the
node's own); missing samples in the stamps the observer received; the CPU of all node
processes. It stops after the first N with a rig below ``--on-time`` % (99.9). Prints a table,
writes JSON and, with ``--results``, doc/results/bench_rigs_per_host.md. The figures mean
something only on an otherwise idle machine: with a 1-minute load average above ``--max-load``
(1.5) nothing is measured (exit 2) unless ``--force``.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Sequence

from rotpend_ros.benchmarks.bench import cpu_window, stream_figures
from rotpend_ros import results
from rotpend_ros.testing.observer import Recorder
from rotpend_ros.testing.processes import (default_domain_id, executable, installed_config,
                                           NodeProcess, ros_env)


#: how the rigs are hosted: a process per node, or every rig in one rigs_node process
MODES = ('processes', 'one_process')


def start_rigs(install: Path, n: int, rate: float, env: dict[str, str], logs: Path,
               mode: str = 'processes') -> dict[str, NodeProcess]:
    """simulator_node and controller_node of N Furuta rigs, one namespace each: a process per
    node, or (``one_process``) one rigs_node process holding them all."""
    config = installed_config(install, 'furuta')
    params = ['--params-file', str(config), '-p', f'timing.sample_rate_hz:={rate}',
              '-p', 'controller.autostart:=false']
    if mode == 'one_process':
        return {'rigs_node': NodeProcess(
            [str(executable(install, 'rigs_node')), *(f'/rig{k}' for k in range(n)),
             '--ros-args', *params], env, logs / f'rigs_node_{n}.log')}
    procs = {}
    for k in range(n):
        for node in ('simulator_node', 'controller_node'):
            procs[f'rig{k}/{node}'] = NodeProcess(
                [str(executable(install, node)), '--ros-args', '-r', f'__ns:=/rig{k}',
                 *params], env, logs / f'rig{k}_{node}.log')
    return procs


def arm(namespace: str, domain: int) -> None:
    """Reset the rig's simulator and enable its controller once commands flow."""
    rec = Recorder(namespace, domain_id=domain)
    try:
        rec.wait_for(lambda r: len(r.data.command) > 10, 60.0, f'{namespace} commands flowing')
        rec.reset_simulator()
        rec.enable_controller(True)
    finally:
        rec.close()


def node_figures(diagnostics: list[tuple[float, str, dict[str, str]]], namespace: str,
                 t0: float, t1: float) -> dict[str, Any]:
    """The rig's simulator_node's own view over the window, from its diagnostics (about 1 Hz,
    the first and the last report around the window): samples, those on time (not published
    late in a catch-up after a late tick), commands received per sample, its round trip p50 /
    p99."""
    name = f'{namespace}/simulator_node'
    points = [v for at, n, v in diagnostics if n == name and t0 - 1.5 <= at <= t1 + 1.5]
    if len(points) < 2:
        return {}
    first, last = points[0], points[-1]

    def delta(key: str) -> float:
        return float(last[key]) - float(first[key])
    samples = delta('samples')
    if samples <= 0:
        return {}
    late = delta('samples_caught_up')  # a tick k samples behind publishes k - 1 of them late
    return {'samples': int(samples),
            'on_time_percent': round(100.0 * (1.0 - late / samples), 3),
            'answered_percent': round(100.0 * min(1.0, delta('commands_received') / samples), 3),
            'round_trip_p50_ms': _number(last.get('round_trip_p50_ms')),
            'round_trip_p99_ms': _number(last.get('round_trip_p99_ms'))}


def _number(text: str | None) -> float | None:
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None


def measure(install: Path, n: int, rate: float, window: float, logs: Path,
            mode: str = 'processes') -> dict[str, Any]:
    """N rigs started (``mode``: :data:`MODES`), armed and observed over ``window`` s; every
    process stopped after."""
    domain = default_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    namespaces = [f'/rig{k}' for k in range(n)]
    procs = start_rigs(install, n, rate, ros_env(install, domain), logs, mode)
    obs = None
    try:
        for ns in namespaces:
            arm(ns, domain)
        obs = Recorder(namespaces, domain_id=domain, depth=1000, executor='events',
                       diagnostics_history=True)
        obs.wait_flowing(200, 60.0)
        cpu, t0, t1 = cpu_window({k: p.popen.pid for k, p in procs.items()}, window)
        threading.Event().wait(1.5)  # the diagnostics that close the window
        with obs.lock:
            diagnostics = list(obs.data.diagnostics_history)
        rigs = {ns: stream_figures(obs, ns, rate, t0, t1) for ns in namespaces}
        nodes = {ns: node_figures(diagnostics, ns, t0, t1) for ns in namespaces}
    finally:
        codes = {name: p.stop() for name, p in procs.items()}
        if obs is not None:
            obs.close()

    def worst(key: str, pick: Any, missing: float) -> float:
        return pick(missing if r.get(key) is None else r[key] for r in nodes.values())
    on_time = min(worst('on_time_percent', min, 0.0), worst('answered_percent', min, 0.0))
    return {
        'rigs': n, 'mode': mode, 'processes': len(procs),
        'on_time_percent_worst': on_time,
        'missing_percent_worst': max(r.get('missing_percent', 100.0) for r in rigs.values()),
        'round_trip_p50_ms_worst': worst('round_trip_p50_ms', max, float('nan')),
        'round_trip_p99_ms_worst': worst('round_trip_p99_ms', max, float('nan')),
        'cpu_percent_total': round(sum(cpu.values()), 1),
        'cpu_percent': cpu, 'exit_codes': codes,
        'per_rig': {ns: {'node': nodes[ns],
                         'observer': {k: v for k, v in r.items()
                                      if k not in ('round_trips_ms', 'window')}}
                    for ns, r in rigs.items()}}


def sweep(install: Path, modes: Sequence[str], rate: float, window: float, largest: int,
          on_time: float, logs: Path) -> dict[str, Any]:
    """Per mode, N = 1, 2, 4 ... up to ``largest`` until a rig holds less than ``on_time`` %
    of its samples on time: the rows and the largest N held (what bench.py's row runs too)."""
    out: dict[str, Any] = {}
    for mode in modes:
        rows: list[dict[str, Any]] = []
        held = 0
        n = 1
        while n <= largest:
            row = measure(install, n, rate, window, logs, mode)
            rows.append(row)
            print(f'{mode} N={n}: {row["on_time_percent_worst"]:.2f} % on time',
                  file=sys.stderr, flush=True)
            if row['on_time_percent_worst'] < on_time:
                break
            held = n
            n *= 2
        out[mode] = {'largest_held': held, 'rows': rows}
    return {'rate_hz': rate, 'window_s': window, 'on_time_required_percent': on_time,
            'largest_tried': largest, 'modes': out}


def table(report: dict[str, Any]) -> str:
    """The rows of every mode and the largest N each held, as text."""
    lines = [f'{"mode":<12}{"N":>3}{"on time, worst rig %":>22}{"missing %":>11}'
             f'{"rtt p50 ms":>12}{"rtt p99 ms":>12}{"CPU % (all)":>13}']
    for mode, m in report['modes'].items():
        for r in m['rows']:
            lines.append(f'{mode:<12}{r["rigs"]:>3}{r["on_time_percent_worst"]:>22.3f}'
                         f'{r["missing_percent_worst"]:>11.2f}'
                         f'{r["round_trip_p50_ms_worst"]:>12.3f}'
                         f'{r["round_trip_p99_ms_worst"]:>12.3f}{r["cpu_percent_total"]:>13.0f}')
    lines.append('')
    for mode, m in report['modes'].items():
        tried = m['rows'][-1]['rigs'] if m['rows'] else 0
        capped = (' (none failed up to the largest N tried)'
                  if m['rows'] and m['largest_held'] == tried else '')
        lines.append(f'{mode}: largest N held at {report["rate_hz"]:g} Hz with >= '
                     f'{report["on_time_required_percent"]:g} % on time: {m["largest_held"]}'
                     + capped)
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Measure N = 1, 2, 4 ... until a rig misses the on-time share; print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--install', type=Path, default=Path('.ws/install'),
                    help='colcon install tree (make build)')
    ap.add_argument('--rate', type=float, default=500.0, help='sample rate, Hz')
    ap.add_argument('--window', type=float, default=10.0, help='measurement window, s')
    ap.add_argument('--max', type=int, default=16, help='largest N tried')
    ap.add_argument('--mode', choices=[*MODES, 'both'], default='both',
                    help='processes: a process per node; one_process: every rig in one '
                    'rigs_node; both (default): one after the other in this run')
    ap.add_argument('--on-time', type=float, default=99.9,
                    help='share of samples on time a rig must hold, %%')
    results.add_arguments(ap, 'bench_rigs_per_host')
    results.add_load_arguments(ap)
    a = ap.parse_args(argv)
    if results.too_loaded('bench_rigs_per_host', a.max_load, a.force):
        return 2
    try:
        executable(a.install, 'simulator_node')
    except FileNotFoundError as err:
        print(f'bench_rigs_per_host: {err}', file=sys.stderr)
        return 1
    load = os.getloadavg()
    modes = MODES if a.mode == 'both' else (a.mode,)
    with tempfile.TemporaryDirectory(prefix='bench_rigs_per_host_') as tmp:
        report = sweep(a.install.resolve(), modes, a.rate, a.window, a.max, a.on_time,
                       Path(tmp))
    report['load_average_before'] = load
    text = (table(report) + '\n(load average before the run: '
            + ', '.join(f'{v:.2f}' for v in load) + ')')
    results.finish(a.out, a.results, 'bench_rigs_per_host',
                   'Simulated rigs per host (bench_rigs_per_host)',
                   argv, report, text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
