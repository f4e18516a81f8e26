"""The soak: ``python -m rotpend_ros.campaigns.soak [--duration S] [--seed S]
[--rigs hil_serial,sim] [--json FILE] [--plot PNG]`` (``make soak``, ``SOAK_S=``, default
1800 s).

Two rigs at once, each in its own ROS domain, balancing: emulator + driver + controller over
serial (tools/hil.py; ``hil_serial``) and simulator_node + controller_node (``sim``). Both get
the same seeded disturbances at the same instants: a tap on the pendulum every 10-20 s (the
emulator's ``impulse`` control line; the simulator's ``simulator_node/impulse`` topic) and a
swing-up restart every few minutes (the driver, or the simulated rig's controller, disabled for
3 s, then enabled). Per rig: balance held between disturbances (% of the time after each
recovery), recoveries, the RSS and open file descriptors of every child at start and end
(/proc), and per minute the round trip p50/p99 (each node's diagnostics at the end of the
minute, over its last samples) with, for the emulated hardware, the device-side Command gaps
(late and missed samples, from the emulator's wire log) and, for the simulator, its late
ticks. One JSON line on stdout, and a figure of the per-minute figures and RSS.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.studies.soak import (balance_report, disturbances, GraphEvents, growth,
                                           wire_minutes)
from rotpend_ros.core.wrapping import wrap_deg
from rotpend_ros.campaigns.faults import WireTail
from rotpend_ros.testing.emulated_rig import (EmulatedRig, EmulatedRigSetup, wait_balanced,
                                              wait_driver_ready)
from rotpend_ros.testing.processes import default_domain_id, emit_report, SOURCE_ROOT, wait_for

OFF_S = 3.0  # a restart: the driver disarmed this long (the pendulum falls), then enabled


def resources(pid: int) -> dict[str, int]:
    """RSS (kB) and open file descriptors of a process, from /proc."""
    rss = 0
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                rss = int(line.split()[1])
    return {'rss_kb': rss, 'fds': len(os.listdir(f'/proc/{pid}/fd'))}


def children_resources(children: dict[str, Any]) -> dict[str, dict[str, int]]:
    """:func:`resources` of each running child (NodeProcess by name)."""
    return {name: resources(child.popen.pid) for name, child in children.items()
            if child.running}


class HilSoakRig:
    """emulator + driver + controller over serial; taps through the emulator."""

    name = 'hil_serial'

    def __init__(self, config: str, work: Path, domain: int,
                 setup: EmulatedRigSetup | None = None) -> None:
        from rotpend_ros.testing.observer import Recorder  # rclpy only where a run needs it
        self.obs = Recorder(domain_id=domain)
        setup = setup or EmulatedRigSetup(via='serial', config=config,
                                          params={'controller.executor': 'events'})
        self.rig = EmulatedRig(setup, work, domain)
        self.tail = WireTail(self.rig.wire_log)

    @property
    def children(self) -> dict[str, Any]:
        return self.rig.children

    def start(self) -> None:
        self.rig.start()
        ready, cleared = wait_driver_ready(self.obs, 60.0, commands=20)
        self.start_faults_cleared = cleared
        if not (ready and wait_for(lambda: self.obs.mode, 10.0)):
            raise RuntimeError(f'{self.name} did not come up (logs in {self.rig.work_dir})')
        if not self.obs.enable_driver(True).success:
            raise RuntimeError(f'the driver refused to arm: {self.obs.driver_diag()}')

    rearms = 0
    fault_reasons: list[str] = []
    start_faults_cleared: list[str] = []  # timing faults latched while the rig came up
    off = False

    def diag(self) -> dict[str, str]:
        return dict(self.obs.driver_diag())

    def keep_armed(self) -> None:
        """An operator's answer to a fault (a stall of a loaded machine trips the command
        watchdog): the wire shows the driver disarmed while it should drive -> clear_fault and
        enable, counted with the reason."""
        last = self.tail.update().commands[-1:]
        if self.off or not last or last[0].enable:
            return
        cleared = self.obs.clear_fault()  # 'cleared: <the faults>; disarmed (call enable)'
        reason = cleared.message.removeprefix('cleared: ').split('; disarmed')[0]
        if self.obs.enable_driver(True).success:
            self.obs.enable_controller(True)  # the fault sent it to idle
            self.rearms += 1
            self.fault_reasons = self.fault_reasons + [reason]

    def impulse(self, value: float) -> None:
        self.rig.children['emulator'].send(f'impulse {value}')

    def disable(self) -> None:
        self.off = True
        self.obs.enable_driver(False)

    def enable(self) -> None:
        if not self.obs.enable_driver(True).success:
            self.obs.clear_fault()
            self.obs.enable_driver(True)
        self.obs.enable_controller(True)  # the disable sent it to idle
        self.off = False

    def close(self) -> dict[str, int]:
        self.tail.update()
        return self.rig.close()


class SimSoakRig:
    """simulator_node + controller_node; taps on the simulator's ``~/impulse`` topic."""

    name = 'sim'

    def __init__(self, config: str, work: Path, domain: int) -> None:
        from rotpend_ros.testing.observer import Recorder
        self.obs = Recorder(domain_id=domain)
        self.work = Path(work)
        self.rig = EmulatedRig(EmulatedRigSetup(via='sim', config=config, params={
            'controller.executor': 'events'}), self.work, domain)
        self._pub = None

    @property
    def children(self) -> dict[str, Any]:
        return self.rig.children

    def start(self) -> None:
        self.rig.start()
        if not wait_for(lambda: self.obs.mode and self.obs.diagnostics_of('simulator_node'),
                        60.0):
            raise RuntimeError(f'{self.name} did not come up (logs in {self.work})')

    rearms = 0

    def diag(self) -> dict[str, str]:
        return self.obs.diagnostics_of('simulator_node')

    def keep_armed(self) -> None:
        """Nothing to re-arm: the simulator has no latched fault."""

    def impulse(self, value: float) -> None:
        from std_msgs.msg import Float64
        if self._pub is None:
            self._pub = self.obs.node.create_publisher(Float64, 'simulator_node/impulse', 10)
        self._pub.publish(Float64(data=value))

    def disable(self) -> None:
        self.obs.enable_controller(False)

    def enable(self) -> None:
        self.obs.enable_controller(True)

    def close(self) -> dict[str, int]:
        return self.rig.close()


def graph_names(obs: Any) -> list[str]:
    """The fully qualified node names the observer's participant has discovered."""
    return [f"{ns.rstrip('/')}/{name}" for name, ns in obs.node.get_node_names_and_namespaces()]


def _minute_snapshot(rigs: list[Any], snaps: dict[str, list[dict[str, str]]]) -> None:
    for r in rigs:
        snaps[r.name].append(r.diag())


def run_soak(duration_s: float, seed: int, work: Path, restart_every_s: float = 180.0,
             config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
             rigs: tuple[str, ...] = ('hil_serial', 'sim'), say: Any = print
             ) -> dict[str, Any]:
    """Run the soak on both rigs at once (the same disturbances at the same instants);
    returns the report."""
    cfg = RigConfig.from_file(config)
    plan = disturbances(duration_s, seed, restart_every_s=restart_every_s)
    domain = default_domain_id()
    kinds = {'hil_serial': HilSoakRig, 'sim': SimSoakRig}
    active = [kinds[name](config, work / name, domain + i) for i, name in enumerate(rigs)]
    snaps: dict[str, list[dict[str, str]]] = {r.name: [] for r in active}
    applied: list[tuple[float, str, float]] = []
    codes: dict[str, dict[str, int]] = {}
    try:
        for r in active:
            r.start()
        for r in active:
            deadline = time.monotonic() + 90.0
            while wait_balanced(r.obs, 1.0, 2.0) is None:
                if time.monotonic() > deadline:
                    raise RuntimeError(f'{r.name}: no first balance within 90 s')
                for other in active:
                    other.keep_armed()
        start_res = {r.name: children_resources(r.children) for r in active}
        t0 = time.monotonic()
        graph = {r.name: GraphEvents.empty() for r in active}
        for r in active:
            graph[r.name].poll(0.0, graph_names(r.obs))
        next_minute = t0 + 60.0
        for d in plan + [None]:
            due = t0 + (duration_s if d is None else d.t)
            next_check = time.monotonic()
            while time.monotonic() < due:
                if time.monotonic() >= next_minute:
                    _minute_snapshot(active, snaps)
                    next_minute += 60.0
                if time.monotonic() >= next_check:
                    for r in active:
                        r.keep_armed()
                        graph[r.name].poll(time.monotonic() - t0, graph_names(r.obs))
                    next_check += 0.5
                time.sleep(min(0.05, max(0.0, due - time.monotonic())))  # pacing a schedule
            if d is None:
                break
            t = time.monotonic()
            if d.kind == 'impulse':
                for r in active:
                    r.impulse(d.value)
            else:
                for r in active:
                    r.disable()
                time.sleep(OFF_S)  # the pendulums fall: a deliberate off time
                for r in active:
                    r.enable()
            applied.append((t, d.kind, d.value))
            say(f'{t - t0:8.1f} s  {d.kind} {d.value:+.4f}')
        t_end = time.monotonic()
        _minute_snapshot(active, snaps)
        end_res = {r.name: children_resources(r.children) for r in active}
        records = {}
        for r in active:
            with r.obs.lock:
                records[r.name] = (list(r.obs.data.state_rx),
                                   [float(wrap_deg(p[1])) for p in r.obs.data.position])
    finally:
        for r in active:
            codes[r.name] = r.close()
            r.obs.close()
    report: dict[str, Any] = {
        'duration_s': round(t_end - t0, 1), 'seed': seed,
        'impulses': sum(1 for _, k, _ in applied if k == 'impulse'),
        'restarts': sum(1 for _, k, _ in applied if k == 'restart'), 'rigs': {},
        'work_dir': str(work)}
    starts = [t0] + [t for t, _, _ in applied]
    for r in active:
        rx, pend = records[r.name]
        balance = balance_report(rx, pend, starts, t_end)
        diag = snaps[r.name]
        if isinstance(r, HilSoakRig):
            minutes = wire_minutes(r.tail.commands, t0, t_end, cfg.dt)
        else:  # no device log: the simulator's own counters, per minute
            n = max(1, math.ceil((t_end - t0) / 60.0 - 0.5))
            minutes = [{'t0_s': 60.0 * i} for i in range(n)]
            for i, row in enumerate(minutes):
                row['late_ticks'] = _float(diag[min(i, len(diag) - 1)].get('late_ticks'))
        for i, row in enumerate(minutes):
            d_i = diag[min(i, len(diag) - 1)] if diag else {}
            row['round_trip_p50_ms'] = _float(d_i.get('round_trip_p50_ms'))
            row['round_trip_p99_ms'] = _float(d_i.get('round_trip_p99_ms'))
        last = diag[-1] if diag else {}
        report['rigs'][r.name] = {
            'balance_held_pct': balance.held_pct, 'recoveries': balance.recoveries,
            'disturbances': balance.disturbances, 'recovery_s': balance.recovery_s,
            'late_samples': sum(m.get('late', 0) for m in minutes),
            'missed_samples': sum(m.get('missed', 0) for m in minutes),
            'minutes': minutes, 'resources_start': start_res[r.name],
            'resources_end': end_res[r.name],
            'growth': growth(start_res[r.name], end_res[r.name]),
            'faults': last.get('faults'), 'overruns': last.get('overruns'),
            'late_ticks': last.get('late_ticks'), 'impulses_seen': last.get('impulses'),
            'discovery': graph[r.name].summary(),
            'exit_codes': codes.get(r.name), 'operator_rearms': r.rearms,
            'rearm_reasons': getattr(r, 'fault_reasons', []),
            'start_faults_cleared': getattr(r, 'start_faults_cleared', [])}
    return report


def _float(text: Any) -> float | None:
    try:
        return round(float(text), 3)
    except (TypeError, ValueError):
        return None


def plot(report: dict[str, Any], path: Path) -> None:
    """Per-minute p99 round trip (and the device-side largest Command gap), and the RSS of
    each process at start and end, per rig."""
    from rotpend_ros.plotting import plt
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
    names: list[str] = []
    start_mb: list[float] = []
    end_mb: list[float] = []
    for rig, rep in report['rigs'].items():
        minutes = [m['t0_s'] / 60.0 for m in rep['minutes']]
        ax1.plot(minutes, [m['round_trip_p99_ms'] for m in rep['minutes']], 'o-',
                 label=f'{rig}: round trip p99')
        if 'gap_max_ms' in rep['minutes'][0]:
            ax1.plot(minutes, [m['gap_max_ms'] for m in rep['minutes']], 's--',
                     label=f'{rig}: largest Command gap (device side)')
        for proc, res in rep['resources_start'].items():
            names.append(f'{rig}\n{proc}')
            start_mb.append(res['rss_kb'] / 1024)
            end_mb.append(rep['resources_end'].get(proc, {}).get('rss_kb', 0) / 1024)
    ax1.set_xlabel('minute')
    ax1.set_ylabel('ms')
    ax1.legend(fontsize=7)
    x = list(range(len(names)))
    ax2.bar([i - 0.2 for i in x], start_mb, width=0.4, label='start')
    ax2.bar([i + 0.2 for i in x], end_mb, width=0.4, label='end')
    ax2.set_xticks(x, names, fontsize=7)
    ax2.set_ylabel('RSS MB')
    ax2.legend(fontsize=7)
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
    parser.add_argument('--rigs', default='hil_serial,sim',
                        help='comma-separated: hil_serial (emulator + driver + controller), '
                        'sim (simulator_node + controller_node); run at once')
    parser.add_argument('--config', default=str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
                        help='rig params file of both rigs')
    parser.add_argument('--work-dir')
    args = parser.parse_args(argv)
    rigs = tuple(r.strip() for r in args.rigs.split(','))
    unknown = set(rigs) - {'hil_serial', 'sim'}
    if unknown or not rigs:
        parser.error(f'--rigs: unknown {sorted(unknown)}; use hil_serial and/or sim')
    if args.duration < 20.0:
        parser.error(f'--duration must be at least 20 s, got {args.duration}')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='soak-'))
    report = run_soak(args.duration, args.seed, work, args.restart_every, args.config,
                      rigs=rigs)
    if args.plot:
        plot(report, Path(args.plot))
    emit_report(report, args.json)
    return 0


if __name__ == '__main__':
    sys.exit(main())
