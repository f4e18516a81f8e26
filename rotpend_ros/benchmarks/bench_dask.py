"""`bench_dask`: the score study on a Dask cluster of separate processes on loopback.

Runs ``score`` as a user does (one process per run) four times on the same draws: on the local
pool, then against a ``dask scheduler`` with one ``dask worker``, with two, and with two of
which one is SIGKILLed mid-run.  Prints wall times and whether each run's JSON (every run of
every draw) equals the local one, writes JSON and, with ``--results``, the page
doc/results/bench_dask.md.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rotpend_ros import results
from rotpend_ros.benchmarks.bench import cpu_seconds
from rotpend_ros.testing.dask_cluster import DaskCluster
from rotpend_ros.testing.processes import ros_env

#: a progress line of the study (core/studies/executor.py): draws done / total
PROGRESS = re.compile(r'score: (\d+)/(\d+) draws')


def workers_cpu_s(cluster: DaskCluster | None) -> float:
    """CPU seconds the cluster's running workers have used so far (0 without a cluster)."""
    if cluster is None:
        return 0.0
    return sum(cpu_seconds(w.popen.pid) for w in cluster.workers if w.running)


def score(args: list[str], out: Path, log: Path, cluster: DaskCluster | None = None,
          kill: bool = False, kill_at: float = 0.3) -> dict[str, Any]:
    """One ``score`` run, on ``cluster`` (None: the local pool of two processes); with ``kill``,
    SIGKILL the cluster's first worker once ``kill_at`` of the draws are done.  Returns the
    process's wall time, the study's own (``score``'s ``wall_s``: the draws, without the
    start-up), the CPU seconds of the surviving workers over the run, the JSON less its wall
    time, and when the kill landed."""
    command = [sys.executable, '-m', 'rotpend_ros.tools.score', *args, '--out', str(out)]
    command += ['--scheduler', cluster.address] if cluster else ['--workers', '2']
    cpu0 = workers_cpu_s(cluster)
    start = time.perf_counter()
    killed_at = None
    with open(log, 'w') as err:
        proc = subprocess.Popen(command, env=ros_env(None, 0), stdout=subprocess.DEVNULL,
                                stderr=err)
        while proc.poll() is None:
            time.sleep(0.2)
            if kill and cluster is not None and killed_at is None:
                done = [(int(a), int(b)) for a, b in PROGRESS.findall(log.read_text())]
                if done and done[-1][0] >= kill_at * done[-1][1]:
                    cpu0 -= cpu_seconds(cluster.workers[0].popen.pid)  # its share is lost
                    cluster.kill_worker(0)
                    killed_at = done[-1]
    wall = time.perf_counter() - start
    cpu = workers_cpu_s(cluster) - cpu0
    if proc.returncode != 0:
        raise RuntimeError(f'score exited {proc.returncode}:\n{log.read_text()}')
    report = json.loads(out.read_text())
    study = report.pop('wall_s')
    return {'wall_s': wall, 'study_s': study, 'workers_cpu_s': cpu, 'report': report,
            'killed_at': killed_at,
            'killed_mid_run': bool(killed_at) and killed_at[0] < killed_at[1]}


def main(argv: list[str] | None = None) -> int:
    """Run the four score runs; exit 1 if a cluster's JSON differs from the local one."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--draws', type=int, default=200)
    ap.add_argument('--controller', action='append', help='score controller (default robust)')
    ap.add_argument('--condition', action='append',
                    help='score condition (repeatable; default model_20)')
    ap.add_argument('--duration', type=float, default=10.0, help='s per robustness run')
    ap.add_argument('--kill-at', type=float, default=0.3,
                    help='fraction of the draws done when a worker is killed')
    results.add_arguments(ap, 'bench_dask')
    a = ap.parse_args(argv)
    args = ['--draws', str(a.draws), '--duration', str(a.duration),
            '--nominal-duration', str(a.duration)]
    for c in a.controller or ['robust']:
        args += ['--controller', c]
    for c in a.condition or ['model_20']:
        args += ['--condition', c]
    runs: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix='bench_dask_') as tmp:
        work = Path(tmp)

        def run(name: str, **kw: Any) -> None:
            runs[name] = score(args, work / f'{name}.json', work / f'{name}.log', **kw)
            print(f'{name}: {runs[name]["wall_s"]:.1f} s', file=sys.stderr, flush=True)
        run('local pool, 2 processes')
        with DaskCluster(work / 'one', workers=1) as cluster:
            run('dask, 1 worker', cluster=cluster)
        with DaskCluster(work / 'two', workers=2) as cluster:
            run('dask, 2 workers', cluster=cluster)
        with DaskCluster(work / 'kill', workers=2) as cluster:
            run('dask, 2 workers, 1 SIGKILLed', cluster=cluster, kill=True, kill_at=a.kill_at)
    local = runs['local pool, 2 processes']['report']
    cases = sum(len(v) for v in local['runs'].values())
    rows = []
    for name, r in runs.items():
        r['same_json'] = r['report'] == local
        kill = ''
        if r['killed_at']:
            kill = f'  worker killed at {r["killed_at"][0]}/{r["killed_at"][1]} draws' + (
                '' if r['killed_mid_run'] else ' (after the last: not mid-run)')
        cpu = f'{r["workers_cpu_s"]:.1f}' if r['workers_cpu_s'] else '-'
        rows.append(f'{name:<32}{r["study_s"]:>9.1f}{r["wall_s"]:>11.1f}{cpu:>13}'
                    f'{"yes" if r["same_json"] else "NO":>11}{kill}')
    one = runs['dask, 1 worker']['study_s']
    two = runs['dask, 2 workers']['study_s']
    text = '\n'.join([f'score {" ".join(args)}: {cases} runs', '',
                      f'{"run":<32}{"draws, s":>9}{"process, s":>11}{"worker CPU s":>13}'
                      f'{"same JSON":>11}', *rows,
                      '', f'2 workers against 1 (draws): {one / two:.2f}x',
                      '(draws: the study\'s own wall time; process: with the start-up; worker '
                      'CPU: of the workers that finished, their CPU time over the run)'])
    report = {'args': args, 'runs_per_study': cases, 'speedup_2_over_1': one / two,
              'runs': {name: {k: v for k, v in r.items() if k != 'report'}
                       for name, r in runs.items()}}
    results.finish(a.out, a.results, 'bench_dask', 'Studies on a Dask cluster (bench_dask)',
                   argv, report, text)
    return 0 if all(r['same_json'] for r in runs.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())
