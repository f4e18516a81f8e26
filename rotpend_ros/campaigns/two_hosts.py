"""Two hosts over DDS: ``python -m rotpend_ros.campaigns.two_hosts [--via
serial|can] [--hold S] [--outage-ms MS] [--json FILE]`` (``make two-hosts``; root).

Makes two network namespaces joined by a veth pair (tools/netns.py; removed at the end) and
runs device_emulator + driver_node (and this tool's observer) on host *a*, controller_node on
host *b*, with DDS discovery across the link (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``,
UDPv4 only: shared memory would cross namespaces on one machine). Three phases, one JSON
line:

1. ``one_host``: the controller on *a* beside the driver; swing-up, balance held ``--hold``
   s; the driver's round trip (sample in, its command back) over its last samples.
2. ``two_hosts``: the same controller restarted on *b*: swing-up and balance across the
   link, the same figures, and the bytes that crossed the veth.
3. ``outage``: the link down for ``--outage-ms`` while balancing. The driver must fault on its
   command watchdog, the board must see its zero (measured from the emulator's wire log), the
   output must stay zero after the link is back while the controller's commands flow again,
   and only clear_fault + enable drives it again (swing-up and balance held).

Exit 0 when every phase held (``ok``), 1 otherwise, 2 when namespaces cannot be made here.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rotpend_ros.core.studies.soak import wire_minutes

#: The discovery set-up on both hosts: multicast discovery on the veth, UDP only.
ACROSS_HOSTS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                    'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def shm_mappings(pid: int) -> int:
    """Fast DDS shared-memory segments a process has mapped (/proc/PID/maps): none expected,
    UDP only; a segment would carry samples between the namespaces past the veth."""
    try:
        with open(f'/proc/{pid}/maps', encoding='ascii', errors='replace') as stream:
            return sum(1 for line in stream if '/dev/shm/fast' in line)
    except OSError:
        return 0


def _fresh_commands(obs: Any, since: float, n: int = 20) -> bool:
    with obs.lock:
        return sum(1 for t in obs.data.command_rx if t > since) >= n


def balance_phase(obs: Any, rig: Any, since: float, hold_s: float, timeout_s: float,
                  dt: float) -> dict[str, Any]:
    """Arm once the controller's commands reach the driver's host, wait for a held balance;
    the driver's round trip and the device-side Command gaps of the held window."""
    from rotpend_ros.testing.emulated_rig import arm_and_balance
    from rotpend_ros.testing.processes import wait_for
    out: dict[str, Any] = {}
    if not wait_for(lambda: _fresh_commands(obs, since)
                    and obs.driver_diag().get('state') in ('disarmed', 'fault'), timeout_s):
        return {**out, 'held': False, 'why': 'no motor_command from the controller',
                'driver': obs.driver_diag()}
    if obs.driver_diag().get('state') == 'fault':
        out['cleared_before_enable'] = obs.driver_diag().get('fault_reason')
        obs.clear_fault()
    run = arm_and_balance(obs, hold_s, timeout_s)
    if run.rearmed_after:
        # A stall of this shared host (the probes of tools/host_latency.py see 30-300 ms)
        # tripped a timing check: the operator cleared it and armed again, counted.
        out['timing_rearms'] = run.rearmed_after
    if run.refused:
        return {**out, 'held': False, 'why': f'enable refused: {run.refused}'}
    if run.began is None:
        return {**out, 'held': False, 'why': f'no balance held {hold_s} s',
                'driver': obs.driver_diag()}
    began = run.began
    t_end = time.monotonic()
    diag = obs.driver_diag()
    gaps = wire_minutes(rig.commands(), began, t_end, dt, minute_s=1e9)[0]
    return {**out, 'held': True, 'balanced_after_s': round(began - run.enabled_at, 2),
            'round_trip_p50_ms': float(diag.get('round_trip_p50_ms', 'nan')),
            'round_trip_p99_ms': float(diag.get('round_trip_p99_ms', 'nan')),
            'device_gap_max_ms': gaps['gap_max_ms'], 'device_gap_p99_ms': gaps['gap_p99_ms']}


def outage_phase(obs: Any, rig: Any, veth: str, outage_s: float, hold_s: float,
                 timeout_s: float, dt: float) -> dict[str, Any]:
    """The link down while balancing: fault, zero on the wire, stays zero, explicit recovery."""
    from rotpend_ros.testing.processes import wait_for
    from rotpend_ros.testing.netns import link_outage
    t_down, t_up = link_outage(veth, outage_s)
    faulted = wait_for(lambda: obs.driver_diag().get('state') == 'fault', 5.0)
    reason = obs.driver_diag().get('fault_reason', '')
    # The controller's commands flow again across the restored link; the output stays zero.
    flowing = wait_for(lambda: _fresh_commands(obs, t_up, 100), 10.0)
    time.sleep(max(0.0, t_up + 1.0 - time.monotonic()))  # a second of commands, disarmed
    commands = [c for c in rig.commands() if c.t >= t_down]
    zero = next((c.t for c in commands if not c.enable), None)
    driven_after = [c for c in commands if zero is not None and c.t > zero and c.enable]
    out = {'outage_ms': round((t_up - t_down) * 1e3, 1), 'faulted': faulted,
           'fault_reason': reason, 'commands_flow_again': flowing,
           'zero_on_wire_after_ms': None if zero is None else round((zero - t_down) * 1e3, 1),
           'driving_commands_before_clear_fault': len(driven_after)}
    recovered = balance_phase(obs, rig, t_up, hold_s, timeout_s, dt)
    out['recovery'] = recovered
    out['ok'] = bool(faulted and reason.startswith('command_watchdog') and zero is not None
                     and not driven_after and flowing and recovered['held'])
    return out


def run_inside(args: argparse.Namespace) -> dict[str, Any]:
    """On host *a* (this process is inside its namespace): the three phases."""
    os.environ.update(ACROSS_HOSTS_ENV)
    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup
    from rotpend_ros.testing.processes import default_domain_id
    from rotpend_ros.testing.netns import link_counters
    from rotpend_ros.testing.observer import Recorder
    dt = RigConfig.from_file(args.config).dt
    domain = default_domain_id()
    work = Path(args.work_dir)
    obs = Recorder(domain_id=domain)
    setup = EmulatedRigSetup(via=args.via, config=args.config, env=dict(ACROSS_HOSTS_ENV))
    rig = EmulatedRig(setup, work, domain)
    report: dict[str, Any] = {'via': args.via, 'hold_s': args.hold, 'work_dir': str(work)}
    try:
        rig.start()
        report['one_host'] = balance_phase(obs, rig, 0.0, args.hold, args.timeout, dt)
        obs.enable_driver(False)  # disarm before the controller moves: no watchdog fault
        rig.children['controller'].stop()
        setup.netns['controller'] = args.peer_netns
        moved_at = time.monotonic()
        rig.start_controller()
        before = link_counters(args.veth)
        report['two_hosts'] = balance_phase(obs, rig, moved_at, args.hold, args.timeout, dt)
        after = link_counters(args.veth)
        report['two_hosts']['veth_bytes'] = {k: after[k] - before[k]
                                             for k in ('rx_bytes', 'tx_bytes')}
        report['shm_mapped'] = {name: shm_mappings(child.popen.pid)
                                for name, child in rig.children.items() if child.running}
        if report['two_hosts']['held']:
            report['outage'] = outage_phase(obs, rig, args.veth, args.outage_ms / 1e3,
                                            args.hold, args.timeout, dt)
    finally:
        report['exit_codes'] = rig.close()
        obs.close()
    report['ok'] = bool(report['one_host'].get('held') and report.get('two_hosts', {}).get('held')
                        and report.get('outage', {}).get('ok')
                        and not any(report.get('shm_mapped', {}).values()))
    return report


def main(argv: list[str] | None = None) -> int:
    from rotpend_ros.testing.processes import emit_report, SOURCE_ROOT
    parser = argparse.ArgumentParser(prog='two_hosts', description=__doc__.split('\n')[0])
    parser.add_argument('--via', choices=('serial', 'can'), default='serial')
    parser.add_argument('--config', default=str(SOURCE_ROOT / 'config' / 'furuta.yaml'))
    parser.add_argument('--hold', type=float, default=10.0, help='s of balance per phase')
    parser.add_argument('--outage-ms', type=float, default=200.0)
    parser.add_argument('--timeout', type=float, default=60.0, help='s per phase')
    parser.add_argument('--json', help='write the report here too')
    parser.add_argument('--work-dir')
    parser.add_argument('--inside', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--peer-netns', help=argparse.SUPPRESS)
    parser.add_argument('--veth', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.inside:
        print(json.dumps(run_inside(args)))
        return 0
    from rotpend_ros.testing.netns import netns_problem, TwoHosts
    problem = netns_problem()
    if problem:
        print(f'two_hosts: cannot make network namespaces here: {problem}', file=sys.stderr)
        return 2
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='two-hosts-'))
    work.mkdir(parents=True, exist_ok=True)
    with TwoHosts() as hosts:
        inner = ['ip', 'netns', 'exec', hosts.a.netns, sys.executable, '-m',
                 'rotpend_ros.campaigns.two_hosts', '--inside', '--peer-netns', hosts.b.netns,
                 '--veth', hosts.a.veth, '--via', args.via, '--config', args.config,
                 '--hold', str(args.hold), '--outage-ms', str(args.outage_ms),
                 '--timeout', str(args.timeout), '--work-dir', str(work)]
        with open(work / 'inside.log', 'wb') as log:
            done = subprocess.run(inner, stdout=subprocess.PIPE, stderr=log,
                                  timeout=6 * args.timeout + 120)
    lines = done.stdout.decode(errors='replace').strip().splitlines()
    if done.returncode != 0 or not lines or not lines[-1].startswith('{'):
        print(f'two_hosts: the run on host a failed (exit {done.returncode}); '
              f'log: {work / "inside.log"}', file=sys.stderr)
        return 1
    report = json.loads(lines[-1])
    report['hosts'] = {'a': [hosts.a.netns, hosts.a.address],
                       'b': [hosts.b.netns, hosts.b.address]}
    emit_report(report, args.json)
    return 0 if report['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
