"""driver.io thread against process in one run: ``python -m rotpend_ros.benchmarks.bench_rig
[--rate 1000] [--duration 60] [--via serial] [--hogs 0] [--results doc/results]``
(``make bench-rig``).

Each mode in turn: device_emulator + driver_node + controller_node balancing over the link at
the rate, observed for ``--duration`` s by the stress run's machinery (campaigns/stress.py,
with ``--hogs`` busy processes and a participant joining every ``--churn-period`` s: none and
one at the start by default). Measured at the device (the emulator's wire log): samples on
time (a driving Command inside each sample period), gaps between driving Commands over 3
periods charged to the host (a stall the per-CPU probes saw) or to the software, the longest
gap; CPU of the rig process and of driver_node (% of one core) and of the controller. The
host is shared: with a 1-minute load average above ``--max-load`` (1.5) nothing is measured
unless ``--force``, and the report says so.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from rotpend_ros.campaigns.stress import RT_MODES, run_stress
from rotpend_ros.results import add_load_arguments, too_loaded
from rotpend_ros.testing.processes import emit_report


def table(report: dict[str, Any]) -> str:
    """One row per link and mode."""
    rows = [f"driver.io at {report['rate_hz']:g} Hz, {report['hogs']} hog(s), load average "
            f"{report['load_before']} before, {report['load_average']} after",
            '| link | io | on time at the device | gaps > 3 periods: software / host | '
            'longest gap | rig process CPU | driver_node CPU | controller CPU | re-arms |',
            '|---|---|---|---|---|---|---|---|---|']
    for link in report['links']:
        if 'error' in link:
            rows.append(f"| {link['via']} | {link['io']} | not measured: "
                        f"{link['error'][:120]} |")
            continue
        cpu = link['cpu_share']
        rig = f"{100 * cpu['rig_process']:.1f} %" if 'rig_process' in cpu else '-'
        rows.append(
            f"| {link['via']} | {link['io']} | {link['on_time_pct']:.3f} % | "
            f"{link['gaps_over_3_samples_software']} / {link['gaps_over_3_samples_host']} | "
            f"{link['gap_max_ms']:.1f} ms | {rig} | {100 * cpu['driver']:.1f} % | "
            f"{100 * cpu['controller']:.1f} % | {link['operator_rearms']} |")
    return '\n'.join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='bench_rig', description=__doc__.split('\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='sample rate, Hz')
    parser.add_argument('--duration', type=float, default=60.0, help='s per mode and link')
    parser.add_argument('--via', default='serial', help='links, comma-separated')
    parser.add_argument('--io', default='thread,process', help=argparse.SUPPRESS)
    parser.add_argument('--hogs', type=int, default=0, help='busy processes beside the rig')
    parser.add_argument('--churn-period', type=float, default=1e6,
                        help='s between participants joining (default: one, at the start)')
    parser.add_argument('--rt', choices=sorted(RT_MODES), default='all')
    add_load_arguments(parser)
    parser.add_argument('--json', help='write the report here too')
    parser.add_argument('--results', type=Path,
                        help='also write the results page bench_rig.md (and .json) here')
    parser.add_argument('--work-dir')
    args = parser.parse_args(argv)
    load = [round(v, 2) for v in os.getloadavg()]
    if too_loaded('bench_rig', args.max_load, args.force):
        return 2
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='bench-rig-'))
    vias = tuple(v.strip() for v in args.via.split(','))
    report: dict[str, Any] = {'links': []}
    for via in vias:
        for io in args.io.split(','):
            try:
                one = run_stress((via,), args.rt, args.duration, args.hogs, args.churn_period,
                                 work, ios=(io,), rate=args.rate)
            except (RuntimeError, TimeoutError, OSError) as err:  # one mode failing
                print(f'bench_rig: {via} {io}: {err}'[:2000], file=sys.stderr)
                report['links'].append({'via': via, 'io': io, 'error': str(err)[:2000]})
                continue
            report.update({k: v for k, v in one.items() if k != 'links'})
            report['links'] += one['links']
    report.update({'rate_hz': args.rate, 'hogs': args.hogs, 'load_before': load,
                   'ok': all('error' not in link for link in report['links'])})
    report['load_average'] = [round(v, 2) for v in os.getloadavg()]
    text = table(report)
    print(text)
    if args.results:
        from rotpend_ros.results import publish
        page = publish(args.results, 'bench_rig', 'driver.io: thread against process (make '
                       'bench-rig)', 'bench_rig ' + ' '.join(
                           argv if argv is not None else sys.argv[1:]), report, text)
        print(f'results page {page}')
    emit_report(report, args.json)
    return 0 if report['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
