"""The soak (issue 11 section 1): ``python -m rotpend_ros.tools.soak [--duration S] [--seed S]
[--json FILE] [--plot PNG]`` (``make soak``, ``SOAK_S=``, default 1800 s).

emulator + driver + controller over serial (tools/hil.py), balancing, with a seeded tap on the
pendulum every 10-20 s (the emulator's ``impulse`` control line) and a swing-up restart every
few minutes (driver disable, 3 s off, enable). Reports per minute the device-side Command gaps
(late and missed samples, from the emulator's wire log) and the driver's round trip p50/p99
(its diagnostics at the end of each minute: the driver's own figure over its last samples),
balance held between disturbances (% of time after each recovery), recoveries, and the RSS and
open file descriptors of every child process at start and end (/proc). One JSON line on
stdout, and a figure of the per-minute figures. The simulator_node half of the issue's soak is
not here yet: simulator_node has no disturbance input.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.studies.soak import (balance_report, disturbances, growth,
                                           wire_minutes)
from rotpend_ros.core.wrapping import wrap_deg
from rotpend_ros.tools.faults import WireTail
from rotpend_ros.tools.hil import HilRig, HilSetup, wait_balanced
from rotpend_ros.tools.launch import default_domain_id, SOURCE_ROOT, wait_for

OFF_S = 3.0  # a restart: the driver disarmed this long (the pendulum falls), then enabled


def resources(pid: int) -> dict[str, int]:
    """RSS (kB) and open file descriptors of a process, from /proc."""
    rss = 0
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                rss = int(line.split()[1])
    return {'rss_kb': rss, 'fds': len(os.listdir(f'/proc/{pid}/fd'))}


def children_resources(rig: HilRig) -> dict[str, dict[str, int]]:
    """:func:`resources` of each running child."""
    return {name: resources(child.popen.pid) for name, child in rig.children.items()
            if child.running}


def run_soak(duration_s: float, seed: int, work: Path, restart_every_s: float = 180.0,
             config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
             say: Any = print) -> dict[str, Any]:
    """Run the soak; returns the report."""
    from rotpend_ros.tools.recorder import Recorder  # rclpy only where a run needs it
    cfg = RigConfig.from_file(config)
    plan = disturbances(duration_s, seed, restart_every_s=restart_every_s)
    domain = default_domain_id()
    setup = HilSetup(via='serial', config=config,
                     params={'controller.executor': 'single_threaded'})
    observer = Recorder(domain_id=domain)
    minutes_diag: list[dict[str, Any]] = []
    applied: list[tuple[float, str, float]] = []
    try:
        with HilRig(setup, work, domain) as rig:
            tail = WireTail(rig.wire_log)
            ready = wait_for(lambda: observer.driver_diag().get('state') == 'disarmed'
                             and observer.mode, 60.0)
            if not ready:
                raise RuntimeError(f'the rig did not come up (logs in {work})')
            if not observer.enable_driver(True).success:
                raise RuntimeError(f'the driver refused to arm: {observer.driver_diag()}')
            if wait_balanced(observer, 1.0, 60.0) is None:
                raise RuntimeError('no first balance within 60 s')
            start_res = children_resources(rig)
            t0 = time.monotonic()
            next_minute = t0 + 60.0
            for d in plan:
                while time.monotonic() < t0 + d.t:
                    now = time.monotonic()
                    if now >= next_minute:
                        minutes_diag.append(dict(observer.driver_diag()))
                        next_minute += 60.0
                    time.sleep(min(0.05, max(0.0, t0 + d.t - now)))  # pacing a schedule
                t = time.monotonic()
                if d.kind == 'impulse':
                    rig.children['emulator'].send(f'impulse {d.value}')
                else:
                    observer.enable_driver(False)
                    time.sleep(OFF_S)  # the pendulum falls: a deliberate off time
                    if not observer.enable_driver(True).success:
                        observer.clear_fault()
                        observer.enable_driver(True)
                applied.append((t, d.kind, d.value))
                say(f'{t - t0:8.1f} s  {d.kind} {d.value:+.4f}')
            while time.monotonic() < t0 + duration_s:
                if time.monotonic() >= next_minute:
                    minutes_diag.append(dict(observer.driver_diag()))
                    next_minute += 60.0
                time.sleep(0.05)  # pacing to the end of the soak
            t_end = time.monotonic()
            minutes_diag.append(dict(observer.driver_diag()))
            end_res = children_resources(rig)
            final_diag = dict(observer.driver_diag())
            tail.update()
            codes = rig.close()
        with observer.lock:
            rx = list(observer.data.state_rx)
            pend = [float(wrap_deg(p[1])) for p in observer.data.position]
    finally:
        observer.close()
    wire = wire_minutes(tail.commands, t0, t_end, cfg.dt)
    for i, row in enumerate(wire):
        diag = minutes_diag[min(i, len(minutes_diag) - 1)]
        row['round_trip_p50_ms'] = _float(diag.get('round_trip_p50_ms'))
        row['round_trip_p99_ms'] = _float(diag.get('round_trip_p99_ms'))
    balance = balance_report(rx, pend, [t0] + [t for t, _, _ in applied], t_end)
    grown = growth(start_res, end_res)
    return {
        'duration_s': round(t_end - t0, 1), 'seed': seed, 'via': 'serial',
        'impulses': sum(1 for _, k, _ in applied if k == 'impulse'),
        'restarts': sum(1 for _, k, _ in applied if k == 'restart'),
        'balance_held_pct': balance.held_pct, 'recoveries': balance.recoveries,
        'disturbances': balance.disturbances, 'recovery_s': balance.recovery_s,
        'late_samples': sum(r['late'] for r in wire),
        'missed_samples': sum(r['missed'] for r in wire),
        'minutes': wire, 'resources_start': start_res, 'resources_end': end_res,
        'growth': grown, 'driver_faults': final_diag.get('faults'),
        'driver_overruns': final_diag.get('overruns'), 'exit_codes': codes,
        'work_dir': str(work)}


def _float(text: Any) -> float | None:
    try:
        return round(float(text), 3)
    except (TypeError, ValueError):
        return None


def plot(report: dict[str, Any], path: Path) -> None:
    """Per-minute p99 round trip and the largest device-side Command gap, and the RSS of
    each process at start and end."""
    from rotpend_ros.tools.plots import plt
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
    minutes = [r['t0_s'] / 60.0 for r in report['minutes']]
    ax1.plot(minutes, [r['round_trip_p99_ms'] for r in report['minutes']], 'o-',
             label='driver round trip p99')
    ax1.plot(minutes, [r['gap_max_ms'] for r in report['minutes']], 's-',
             label='largest Command gap (device side)')
    ax1.set_xlabel('minute')
    ax1.set_ylabel('ms')
    ax1.legend()
    names = sorted(report['resources_start'])
    for i, name in enumerate(names):
        ax2.bar([i - 0.2, i + 0.2], [report['resources_start'][name]['rss_kb'] / 1024,
                                     report['resources_end'].get(name, {}).get('rss_kb', 0)
                                     / 1024], width=0.4)
    ax2.set_xticks(range(len(names)), names)
    ax2.set_ylabel('RSS MB (start, end)')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='soak', description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=1800.0, help='s')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--restart-every', type=float, default=180.0,
                        help='s between swing-up restarts')
    parser.add_argument('--json', help='write the report here too')
    parser.add_argument('--plot', help='PNG of the per-minute figures')
    parser.add_argument('--work-dir')
    args = parser.parse_args(argv)
    if args.duration < 20.0:
        parser.error(f'--duration must be at least 20 s, got {args.duration}')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='soak-'))
    report = run_soak(args.duration, args.seed, work, args.restart_every)
    if args.plot:
        plot(report, Path(args.plot))
    line = json.dumps(report)
    if args.json:
        Path(args.json).write_text(line + '\n')
    print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
