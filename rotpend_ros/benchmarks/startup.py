"""Start-up as a ROS user meets it: each node's first sample after ``ros2 run``, a fresh
``colcon build`` then the simulator's first joint_states, and autostart with the board late.

    python -m rotpend_ros.benchmarks.startup --install .ws/install [--runs 3]
        [--fresh-build] [--late-board 10] [--json out.json] [--results doc/results]

Rows (each node started as ``ros2 run`` starts it: the installed executable, the rig's params
file; a fresh observer already on the domain, so the figure is the node's own start plus its
discovery, as a user's ``ros2 topic echo`` sees it):
- simulator_node: spawn to the first joint_states;
- controller_node, a simulator running: spawn to its first motor_command;
- driver_node, the emulated board on a pty running: spawn to its first joint_states (the
  configure: link open, calibration on the first device frame);
- fresh build (``--fresh-build``): ``colcon build`` into an empty workspace, then the
  simulator's first joint_states on its first start;
- late board (``--late-board N``; ``--io thread,process``: N starts per driver.io mode): N
  starts of driver_node + controller_node with autostart and the board started 3 s after
  them; a start counts when no fault was latched before the first enable and the rig
  balanced after the controller's and the driver's enable.
Each node also prints how long its start took ('up X s after the process start'); the table
shows both.
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from rotpend_ros.results import command_line, publish
from rotpend_ros.ros.paths import SOURCE_ROOT
from rotpend_ros.testing.emulated_rig import (arm_and_balance, EmulatedRig, EmulatedRigSetup,
                                              wait_driver_ready)
from rotpend_ros.testing.observer import Recorder
from rotpend_ros.testing.processes import (default_domain_id, installed_config, NodeProcess,
                                           wait_for)

#: the issue's figures: a warm start within this, s; the first start after a build
WARM_BOUND_S, FRESH_BOUND_S = 2.0, 3.0
_UP = re.compile(r'up (\d+\.\d+) s after the process start')


def _rig(install: Path, domain: int, work: Path, **params: Any) -> EmulatedRig:
    """A simulated rig from the install tree (the rig's params file, the children started one
    by one: ``start_device`` the simulator, ``start_controller``)."""
    setup = EmulatedRigSetup(via='sim', config=str(installed_config(install, 'furuta')),
                             install=str(install), params=params)
    return EmulatedRig(setup, work, domain).start(device=False, nodes=False)


def _first(observer: Recorder, seen: Callable[[Recorder], int], timeout_s: float,
           t_spawn: float) -> float | None:
    """Seconds from ``t_spawn`` until ``seen`` counts more than it did at the spawn."""
    before = seen(observer)
    t = wait_for(lambda: seen(observer) > before and time.monotonic(), timeout_s, 0.005)
    return None if t is None else t - t_spawn


def _samples(observer: Recorder) -> int:
    with observer.lock:
        return len(observer.data.state_t)


def _commands(observer: Recorder) -> int:
    with observer.lock:
        return len(observer.data.command)


def _self_reported(proc: NodeProcess) -> float | None:
    found = _UP.search(proc.output())
    return float(found.group(1)) if found else None


def _observer(domain: int) -> Recorder:
    """A fresh observer per start (as a user's ``ros2 topic echo``: one that saw the previous
    start's participant waits for its discovery to forget it), up before the node starts."""
    observer = Recorder(domain_id=domain)
    time.sleep(OBSERVER_UP_S)
    return observer


#: the observer's own participant announced before the timed start, s
OBSERVER_UP_S = 1.0


def _timed_start(observer: Recorder, spawn: Callable[[], NodeProcess],
                 seen: Callable[[Recorder], int]) -> tuple[float | None, float | None]:
    """Spawn a node: (s to the first message ``seen`` counts, its own 'up' figure); the node
    is stopped after."""
    t0 = time.monotonic()
    proc = spawn()
    try:
        first = _first(observer, seen, 30.0, t0)
        wait_for(lambda: _self_reported(proc) is not None, 5.0)
        return first, _self_reported(proc)
    finally:
        proc.stop()


def time_simulator(install: Path, domain: int, work: Path, runs: int) -> dict[str, Any]:
    """spawn -> first joint_states of simulator_node, ``runs`` times."""
    out = []
    for k in range(runs):
        rig = _rig(install, domain + k, work / f'sim{k}')
        try:
            with _observer(domain + k) as observer:
                out.append(_timed_start(observer, rig.start_device, _samples))
        finally:
            rig.close()
    return _row('simulator_node: first joint_states', out)


def time_controller(install: Path, domain: int, work: Path, runs: int) -> dict[str, Any]:
    """spawn -> first motor_command of controller_node, a simulator running."""
    out = []
    for k in range(runs):
        rig = _rig(install, domain + k, work / f'controller{k}',
                   **{'controller.autostart': False})
        try:
            rig.start_device()
            with _observer(domain + k) as observer:
                observer.wait_for(lambda r: len(r.data.state_t) > 10, 30.0, 'joint_states')
                out.append(_timed_start(observer, rig.start_controller, _commands))
        finally:
            rig.close()
    return _row('controller_node: first motor_command', out)


def time_driver(install: Path, domain: int, work: Path, runs: int) -> dict[str, Any]:
    """spawn -> first joint_states of driver_node, the emulated board running."""
    out = []
    for k in range(runs):
        rig = EmulatedRig(EmulatedRigSetup(via='serial', controller=False, install=str(install)),
                          work / f'driver{k}', domain + k)
        try:
            rig.start(nodes=False)
            with _observer(domain + k) as observer:  # its wait: the board streams meanwhile
                out.append(_timed_start(observer, rig.start_driver, _samples))
        finally:
            rig.close()
    return _row('driver_node: first joint_states', out)


def fresh_build(domain: int, work: Path) -> dict[str, Any]:
    """colcon build into an empty workspace, then the simulator's first joint_states."""
    t_build = time.monotonic()
    done = subprocess.run(
        [str(Path(sys.executable).with_name('colcon')), '--log-base', str(work / 'log'),
         'build', '--base-paths', str(SOURCE_ROOT), '--build-base', str(work / 'build'),
         '--install-base', str(work / 'install'), '--event-handlers', 'console_direct-'],
        capture_output=True, text=True)
    build_s = time.monotonic() - t_build
    if done.returncode != 0:
        raise RuntimeError('colcon build failed: ' + done.stderr[-2000:])
    row = time_simulator(work / 'install', domain, work, 1)
    row.update(name='fresh colcon build, then simulator_node: first joint_states',
               build_s=round(build_s, 1), bound_s=FRESH_BOUND_S)
    return row


def late_board(install: Path, domain: int, work: Path, starts: int, delay_s: float = 3.0,
               io: str = 'thread') -> dict[str, Any]:
    """``starts`` autostart starts of driver + controller with the board ``delay_s`` late
    (``io``: driver.io)."""
    clean = balanced = 0
    notes = []
    with Recorder(domain_id=domain) as observer:
        for k in range(starts):
            observer.forget()
            setup = EmulatedRigSetup(via='serial', install=str(install),
                                     params={'driver.configure_retry_s': 0.5, 'driver.io': io})
            rig = EmulatedRig(setup, work / f'late{k}', domain)
            try:
                rig.start(device=False)
                time.sleep(delay_s)
                rig.start_device()
                ready, cleared = wait_driver_ready(observer, 60.0, commands=20, clears=0)
                clean += ready and not cleared
                run = arm_and_balance(observer, 2.0, 60.0, rearms=0) if ready else None
                balanced += run is not None and run.began is not None
                if not ready or run is None or run.began is None:
                    notes.append(f'start {k + 1}: {observer.driver_diag().get("fault_reason")}')
            finally:
                rig.close()
    return {'name': f'autostart, board {delay_s:g} s late, driver.io {io}: clean starts / '
            'balanced',
            'starts': starts, 'clean': clean, 'balanced': balanced, 'notes': notes}


def _row(name: str, runs: list[tuple[float | None, float | None]]) -> dict[str, Any]:
    firsts = [f for f, _ in runs if f is not None]
    ups = [u for _, u in runs if u is not None]
    return {'name': name, 'runs': len(runs), 'missing': len(runs) - len(firsts),
            'median_s': round(statistics.median(firsts), 3) if firsts else None,
            'max_s': round(max(firsts), 3) if firsts else None,
            'self_reported_up_s': round(statistics.median(ups), 2) if ups else None,
            'bound_s': WARM_BOUND_S}


def table(rows: list[dict[str, Any]]) -> str:
    """The printed table."""
    lines = [f'{"row":<62} {"median s":>9} {"max s":>7} {"up s":>6} {"bound":>6}']
    for r in rows:
        if 'starts' in r:
            lines.append(f'{r["name"]:<62} {r["clean"]:>4}/{r["starts"]:<4} '
                         f'{r["balanced"]:>4}/{r["starts"]:<4}')
            lines += [f'    {note}' for note in r['notes']]
            continue
        fmt = (lambda v: '-' if v is None else f'{v:.3f}')
        extra = f'  (build {r["build_s"]} s)' if 'build_s' in r else ''
        lines.append(f'{r["name"]:<62} {fmt(r["median_s"]):>9} {fmt(r["max_s"]):>7} '
                     f'{fmt(r["self_reported_up_s"]):>6} {r["bound_s"]:>6.1f}{extra}')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the rows asked for; exit 1 if a bound or a late-board start failed."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--install', type=Path, default=SOURCE_ROOT / '.ws' / 'install',
                    help='colcon install base (make build: .ws/install)')
    ap.add_argument('--runs', type=int, default=3, help='starts per node (warm)')
    ap.add_argument('--fresh-build', action='store_true',
                    help='also colcon build into an empty workspace and time the first start')
    ap.add_argument('--late-board', type=int, default=0, metavar='N',
                    help='also N autostart starts with the board started late')
    ap.add_argument('--io', default='thread',
                    help='driver.io of the late-board starts: thread, process or both '
                    '(thread,process: N starts each)')
    ap.add_argument('--json', type=Path, help='write the rows here')
    ap.add_argument('--results', type=Path, help='write the results page startup.md here')
    a = ap.parse_args(argv)
    install, domain = a.install.resolve(), default_domain_id()
    with tempfile.TemporaryDirectory(prefix='startup-') as tmp:
        work = Path(tmp)
        rows = [time_simulator(install, domain, work, a.runs),
                time_controller(install, domain, work, a.runs),
                time_driver(install, domain, work, a.runs)]
        if a.fresh_build:
            rows.append(fresh_build(domain, work / 'fresh'))
        for io in (a.io.split(',') if a.late_board else ()):
            rows.append(late_board(install, domain, work / io, a.late_board, io=io.strip()))
    text = table(rows)
    print(text)
    report = {'rows': rows}
    if a.json:
        a.json.write_text(json.dumps(report, indent=1) + '\n', encoding='utf-8')
    if a.results:
        page = publish(a.results, 'startup', 'Start-up (ros2 run to the first sample)',
                       command_line('startup', argv), report, text)
        print(f'results page {page}')
    failed = any(r.get('missing') or (r.get('max_s') or 0.0) > r.get('bound_s', 1e9)
                 for r in rows if 'runs' in r)
    failed |= any(r['clean'] < r['starts'] or r['balanced'] < r['starts']
                  for r in rows if 'starts' in r)
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
