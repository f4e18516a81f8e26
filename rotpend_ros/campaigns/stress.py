"""The stress run: ``python -m rotpend_ros.campaigns.stress [--duration S]
[--via serial,can] [--rt all|driver|none] [--hogs N] [--churn-period S] [--io thread,process]
[--param-bursts N] [--burst-size 20] [--rate HZ] [--json FILE]`` (``make stress``,
``STRESS_S=``, default 300 s per link; ``--io``: each link once per ``driver.io`` mode, in
turn).

Per link, one after the other: device_emulator + driver_node + controller_node balancing,
then for ``--duration`` s a CPU hog per core (busy Python loops at normal priority) and a
participant that joins the rig's domain, subscribes joint_states and diagnostics (a
``ros2 topic echo``), and leaves again, every ``--churn-period`` s. Measured on the device
side (the emulator's wire log): gaps between driving Commands longer than 3 sample periods
(the goal: none), late and missed samples, the largest gap; from the observer: balance held
(% of samples within 2 deg), DDS discovery events; from the driver: faults (each re-armed, as
an operator would, and counted), overruns, its round trip; the hogs' CPU.
A wake-up probe per CPU (tools/host_latency.py) runs beside the rig, and each gap over 3
samples is charged to the host (a stall of the machine itself explains it) or to the software.
Per participant that joined: the longest device-side gap in the JOIN_EFFECT_S after it, in
sample periods (its p99 over the joins is the figure).

``--param-bursts N``: N times in the window, evenly spaced, ``--burst-size`` processes start at
once, each a new participant that lists driver_node's parameters and reads them all (what
``ros2 param dump`` does) and leaves; a burst counts as passed when every reader got its
values, the driver latched no fault from its start to BURST_EFFECT_S after its last reader
ended, and the pendulum stayed within 2 deg of upright over that window.

``--rt``: ``all`` runs the driver's I/O thread at SCHED_FIFO 40, the rest of the driver process
at 35 and the controller process at 30 (``chrt``); ``driver`` the driver only; ``none``
neither. The emulator and its pty bridge stand
for the board and its cable and stay at FIFO 40 in every mode. Where the OS refuses real-time
priority the nodes say so in their logs and run normally.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.device.wire_log import CommandRecord
from rotpend_ros.core.measure.host_latency import split_gaps
from rotpend_ros.core.studies.soak import balance_report, GraphEvents, wire_minutes
from rotpend_ros.core.wrapping import wrap_deg
from rotpend_ros.testing.emulated_rig import EmulatedRigSetup, wait_balanced
from rotpend_ros.benchmarks.host_latency import HostProbes, stalls_of, summary
from rotpend_ros.testing.processes import (default_domain_id, emit_report, ros_env, SOURCE_ROOT,
                                           wait_for)
from rotpend_ros.campaigns.soak import graph_names, HilSoakRig

#: --rt mode -> SCHED_FIFO priorities (0: normal) of the driver's I/O thread, the rest of the
#: driver process, and the controller process
RT_MODES = {'all': (40, 35, 30), 'driver': (40, 35, 0), 'none': (0, 0, 0)}
DEVICE_RT = 40  # the emulator and its bridge: the board and its cable, not the host's load
PROBE_SETTLE_S = 2.0  # the host probes' start-up (imports, mlockall) is not part of the window
JOIN_WINDOW_S = 0.2  # a gap that begins this soon after a participant joined is charged to it
GAP_LIMIT_SAMPLES = 3  # the goal: no device-side gap between driving Commands beyond this
JOIN_EFFECT_S = 2.0  # a participant's discovery traffic is over within this of its join
BURST_EFFECT_S = 1.0  # a burst's window runs on this long after its last reader ended
BURST_READER_TIMEOUT_S = 60.0  # a reader that has not read within this failed


def read_parameters(domain: int, node_name: str) -> int:
    """One ``ros2 param dump``-like participant: join the domain, list ``node_name``'s
    parameters, read them all, leave. Prints how many it read; 0 when it read them all."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter_client import AsyncParameterClient

    from rotpend_ros.ros.dds import default_to_udp
    default_to_udp()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node(f'stress_param_reader_{os.getpid()}', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    client = AsyncParameterClient(node, node_name)
    deadline = time.monotonic() + BURST_READER_TIMEOUT_S

    def wait(future: Any) -> Any:
        executor.spin_until_future_complete(future, max(0.1, deadline - time.monotonic()))
        return future.result() if future.done() else None

    read = 0
    try:
        if client.wait_for_services(BURST_READER_TIMEOUT_S):
            listed = wait(client.list_parameters())
            names = list(listed.result.names) if listed is not None else []
            values = wait(client.get_parameters(names)) if names else None
            read = len(values.values) if values is not None else 0
            ok = bool(names) and read == len(names)
        else:
            names, ok = [], False
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    print(f'read {read} of {len(names)} parameters', flush=True)
    return 0 if ok else 1


def param_burst(domain: int, size: int, work: Path, index: int) -> dict[str, Any]:
    """``size`` parameter readers of driver_node at once; (start, end, readers that read
    everything). Blocks until the last one ended."""
    env = ros_env(None, domain)
    logs = [work / f'burst{index}_{k}.log' for k in range(size)]
    began = time.monotonic()
    procs = []
    for log in logs:
        with open(log, 'wb') as out:
            procs.append(subprocess.Popen(
                [sys.executable, '-m', 'rotpend_ros.campaigns.stress', '--read-parameters',
                 str(domain)], env=env, stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True))
    codes = []
    for proc in procs:
        try:
            codes.append(proc.wait(BURST_READER_TIMEOUT_S + 30.0))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes.append(proc.wait())
    return {'began': began, 'ended': time.monotonic(), 'readers': size,
            'read_all': sum(code == 0 for code in codes)}


def churn(domain: int, period_s: float) -> int:
    """Join the domain, echo joint_states and diagnostics for half a period once discovery
    matched the rig, leave; repeat until SIGTERM. Prints one line per participant that joined;
    returns 0."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, JOINT_STATES, SENSOR_QOS
    from rotpend_ros.ros.dds import default_to_udp
    default_to_udp()  # the same discovery set-up as the rig's nodes, so it meets them
    print(f'churn: up in domain {domain}', flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    n, next_t = 0, time.monotonic()
    while not stop:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        joined_at = time.monotonic()
        node = Node(f'stress_churn_{n}', context=context)
        states = node.create_subscription(JointState, JOINT_STATES, lambda _: None, SENSOR_QOS)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, lambda _: None, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        # A join is complete once discovery matched the rig (its joint_states publisher): on a
        # slow host that takes longer than half a period, and a participant gone before it
        # was discovered is not the load this run is about. Then it stays half a period.
        matched_by = time.monotonic() + 2.0 * period_s
        while states.get_publisher_count() == 0 and time.monotonic() < matched_by \
                and not stop:
            executor.spin_once(timeout_sec=0.05)
        leave = time.monotonic() + period_s / 2
        while time.monotonic() < leave and not stop:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        n += 1
        print(f'joined {n} at {joined_at:.6f}', flush=True)
        next_t += period_s
        time.sleep(max(0.0, next_t - time.monotonic()))  # the churn's own schedule
    return 0


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, s (/proc/PID/stat)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Load:
    """The hogs and the churning participant; a context manager that stops them all."""

    def __init__(self, hogs: int, domain: int, churn_period_s: float, work: Path) -> None:
        env = ros_env(None, domain)
        self.log_path = work / 'churn.log'
        self._churn_log = open(self.log_path, 'wb')
        self.churn = subprocess.Popen(
            [sys.executable, '-m', 'rotpend_ros.campaigns.stress', '--churn-domain', str(domain),
             '--churn-period', str(churn_period_s)], env=env, stdout=self._churn_log,
            stderr=subprocess.STDOUT, start_new_session=True)
        # Its imports take seconds on a busy host: the window starts once it churns.
        wait_for(lambda: 'churn: up' in self.log_path.read_text(errors='replace'), 60.0)
        self.hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                                      start_new_session=True) for _ in range(hogs)]
        self.t0 = time.monotonic()

    def __enter__(self) -> Load:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> dict[str, Any]:
        """Stop everything; the hogs' CPU share and the participants that joined."""
        elapsed = time.monotonic() - self.t0
        share = []
        for hog in self.hogs:
            if hog.poll() is None:
                share.append(round(cpu_seconds(hog.pid) / elapsed, 3))
                hog.kill()
            hog.wait()
        if self.churn.poll() is None:
            self.churn.terminate()
            try:
                self.churn.wait(10.0)
            except subprocess.TimeoutExpired:
                self.churn.kill()
                self.churn.wait()
        self._churn_log.close()
        self.hogs = []
        joins = [float(line.rsplit(' ', 1)[1]) for line in
                 self.log_path.read_text(errors='replace').splitlines()
                 if line.startswith('joined')]
        return {'hog_cpu_share': share, 'participants_joined': len(joins), 'join_times': joins}


def rig_process_of(driver_pid: int) -> int | None:
    """The pid of driver_node's rig process (``driver.io: process``), None if it has none."""
    try:
        with open(f'/proc/{driver_pid}/task/{driver_pid}/children') as stream:
            children = stream.read().split()
        for pid in children:
            with open(f'/proc/{pid}/cmdline', 'rb') as stream:
                if b'rotpend_ros.core.rig.process' in stream.read():
                    return int(pid)
    except OSError:
        pass
    return None


def stress_link(via: str, rt: str, duration_s: float, hogs: int, churn_period_s: float,
                work: Path, domain: int, config: str, say: Any = print,
                executor: str = 'events', io: str = 'thread',
                rate: float | None = None, param_bursts: int = 0,
                burst_size: int = 20, control: str = 'topic') -> dict[str, Any]:
    """One link under load (``io``: driver.io; ``control``: driver.control, in_loop runs the
    law in the rig process and starts no controller_node; ``rate``: timing.sample_rate_hz of
    every process, None: the config's; ``param_bursts`` bursts of ``burst_size`` parameter
    readers in the window); returns its figures."""
    driver_rt, driver_process_rt, controller_rt = RT_MODES[rt]
    extra = {'timing.sample_rate_hz': rate} if rate else {}
    dt = RigConfig.from_file(config, extra).dt
    in_loop = control == 'in_loop'
    if in_loop:
        extra['driver.control'] = 'in_loop'
    setup = EmulatedRigSetup(via=via, config=config, rt_priority=driver_rt, device_rt=DEVICE_RT,
                             driver_process_rt=driver_process_rt, controller_rt=controller_rt,
                             params={'controller.executor': executor,
                                     'driver.executor': executor, 'driver.io': io, **extra},
                             controller=not in_loop)
    mode = f'{io}_in_loop' if in_loop else io
    rig = HilSoakRig(config, work / f'{via}_{mode}', domain, setup=setup)
    rig.name = via
    try:
        rig.start()
        if in_loop:  # the law waits for its own enable, as controller_node does
            rig.obs.enable_controller(True)
        deadline = time.monotonic() + 90.0
        while wait_balanced(rig.obs, 1.0, 2.0) is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f'{via}: no first balance within 90 s')
            rig.keep_armed()
        graph = GraphEvents.empty()
        graph.poll(0.0, graph_names(rig.obs))
        pids = {name: child.popen.pid for name, child in rig.children.items()}
        rig_pid = rig_process_of(pids['driver'])
        if rig_pid is not None:
            pids['rig_process'] = rig_pid
        with (Load(hogs, domain, churn_period_s, work / f'{via}_{mode}') as load,
              HostProbes(work / f'{via}_{mode}' / 'probes') as probes):
            time.sleep(PROBE_SETTLE_S)
            t0 = time.monotonic()
            cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
            say(f'{via}: balancing; {hogs} hog(s) and a participant every {churn_period_s} s '
                f'for {duration_s:.0f} s (rt {rt})')
            burst_at = [t0 + duration_s * (k + 0.5) / param_bursts
                        for k in range(param_bursts)]
            bursts: list[dict[str, Any]] = []
            bursting: Any = None
            while time.monotonic() < t0 + duration_s or bursting is not None:
                if bursting is None and burst_at and time.monotonic() >= burst_at[0]:
                    burst_at.pop(0)
                    bursting = _BurstThread(domain, burst_size, work / f'{via}_{mode}',
                                            len(bursts), rig.diag().get('faults'))
                if bursting is not None and bursting.done(BURST_EFFECT_S):
                    bursts.append(bursting.result(rig.diag().get('faults')))
                    bursting = None
                rig.keep_armed()
                graph.poll(time.monotonic() - t0, graph_names(rig.obs))
                time.sleep(0.25)  # the operator's polling period
            t1 = time.monotonic()
            host = probes.stop()
            cpu = {name: round((cpu_seconds(pid) - cpu0[name]) / (t1 - t0), 3)
                   for name, pid in pids.items()}
            loaded = load.stop()
        diag = rig.diag()
        rig.tail.update()
        with rig.obs.lock:
            rx = list(rig.obs.data.state_rx)
            pend = [float(wrap_deg(p[1])) for p in rig.obs.data.position]
    finally:
        codes = rig.close()
        rig.obs.close()
    for burst in bursts:
        window = [p for t, p in zip(rx, pend) if burst['began'] <= t <= burst['window_end']]
        burst['pendulum_max_deg'] = round(max((abs(p) for p in window), default=float('nan')),
                                          2)
        burst['passed'] = (burst['read_all'] == burst['readers'] and not burst['faulted']
                           and bool(window) and burst['pendulum_max_deg'] <= 2.0)
    minutes = wire_minutes(rig.tail.commands, t0, t1, dt)
    whole = wire_minutes(rig.tail.commands, t0, t1, dt, minute_s=1e9)[0]
    balance = balance_report(rx, pend, [t0], t1, hold_s=0.0)
    events = graph.summary()
    return {
        'via': via, 'io': io, 'control': control, 'rt': rt, 'duration_s': round(t1 - t0, 1),
        'sample_period_s': dt,
        'on_time_pct': round(100.0 * (1.0 - whole['missed'] * dt / (t1 - t0)), 3),
        'gaps_over_3_samples': whole['over_3'], 'late_samples': whole['late'],
        'missed_samples': whole['missed'], 'gap_max_ms': whole['gap_max_ms'],
        'gap_p99_ms': whole['gap_p99_ms'], 'commands': whole['commands'],
        'balance_held_pct': balance.held_pct, 'operator_rearms': rig.rearms,
        'rearm_reasons': rig.fault_reasons, 'driver_faults': diag.get('faults'),
        'driver_overruns': diag.get('overruns'), 'driver_late_max_s': diag.get('late_max_s'),
        'round_trip_p50_ms': diag.get('round_trip_p50_ms'),
        'round_trip_p99_ms': diag.get('round_trip_p99_ms'),
        'discovery_joined': events['joined'], 'discovery_left': events['left'],
        **loaded, 'cpu_share': cpu, 'minutes': minutes, 'exit_codes': codes,
        'param_bursts': [{k: (round(v - t0, 2) if k in ('began', 'ended', 'window_end') else v)
                          for k, v in b.items()} for b in bursts],
        'param_bursts_passed': sum(b['passed'] for b in bursts),
        **join_gaps(rig.tail.commands, loaded['join_times'], dt),
        **host_figures(rig.tail.commands, t0, t1, dt, host, loaded['join_times'])}


class _BurstThread:
    """A parameter burst run beside the operator's loop (which keeps the rig armed)."""

    def __init__(self, domain: int, size: int, work: Path, index: int,
                 faults_before: str | None) -> None:
        import threading
        self.faults_before = faults_before
        self._result: dict[str, Any] = {}
        self._thread = threading.Thread(
            target=lambda: self._result.update(param_burst(domain, size, work, index)),
            daemon=True)
        self._thread.start()

    def done(self, after_s: float) -> bool:
        """The readers ended ``after_s`` ago or more."""
        return (not self._thread.is_alive()
                and time.monotonic() >= self._result['ended'] + after_s)

    def result(self, faults_after: str | None) -> dict[str, Any]:
        """The burst's figures; ``faulted``: the driver's fault count moved over it."""
        return {**self._result, 'window_end': self._result['ended'] + BURST_EFFECT_S,
                'faulted': faults_after != self.faults_before}


def join_gaps(commands: list[CommandRecord], join_times: list[float],
              dt: float) -> dict[str, Any]:
    """Per participant that joined, the longest device-side gap between driving Commands in
    the JOIN_EFFECT_S after it, in sample periods; their p99 and maximum."""
    times = np.array([c.t for c in commands if c.enable])
    worst = []
    for joined in join_times:
        inside = times[(times >= joined) & (times <= joined + JOIN_EFFECT_S)]
        if inside.size > 1:
            worst.append(float(np.max(np.diff(inside))) / dt)
    return {'join_gap_p99_periods': round(float(np.percentile(worst, 99)), 2) if worst else None,
            'join_gap_max_periods': round(max(worst), 2) if worst else None,
            'joins_measured': len(worst)}


def host_figures(commands: list[CommandRecord], t0: float, t1: float, dt: float,
                 probes: list[dict[str, Any]], join_times: list[float]) -> dict[str, Any]:
    """The host probes' stalls over 3 samples beside the device-side gaps over 3 samples,
    split into the host's and the software's (core/measure/host_latency.py); how many of the
    software's began within JOIN_WINDOW_S of a participant joining."""
    window = [c for c in commands if t0 <= c.t < t1]
    limit = GAP_LIMIT_SAMPLES * dt
    stalls = stalls_of(probes)
    verdict = split_gaps([c.t for c in window], [c.enable for c in window], limit, stalls)
    longest = max((s.duration for s in stalls), default=0.0)
    return {'host_realtime': summary(probes)['realtime'],
            'host_stalls_over_3_samples': sum(s.duration > limit for s in stalls),
            'host_stall_max_ms': round(longest * 1e3, 2),
            'gaps_over_3_samples_host': verdict.host,
            'gaps_over_3_samples_software': len(verdict.software),
            'software_gaps_after_join': sum(
                any(0.0 <= t - g - j <= JOIN_WINDOW_S for j in join_times)
                for t, g in verdict.software),
            'software_gaps': [[round(t - t0, 3), round(g * 1e3, 2)]
                              for t, g in verdict.software[:50]]}


def run_stress(vias: tuple[str, ...], rt: str, duration_s: float, hogs: int,
               churn_period_s: float, work: Path,
               config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
               say: Any = print, executor: str = 'events', ios: tuple[str, ...] = ('thread',),
               rate: float | None = None, param_bursts: int = 0,
               burst_size: int = 20) -> dict[str, Any]:
    """Every link in turn, each in every mode of ``ios`` (thread, process: driver.io with
    the topic loop; in_loop: the process with the law in it); the report."""
    domain = default_domain_id()
    links = [stress_link(via, rt, duration_s, hogs, churn_period_s, work, domain, config, say,
                         executor, 'process' if mode == 'in_loop' else mode, rate,
                         param_bursts, burst_size,
                         'in_loop' if mode == 'in_loop' else 'topic')
             for via in vias for mode in ios]
    return {'rt': rt, 'hogs': hogs, 'churn_period_s': churn_period_s, 'executor': executor,
            'rate_hz': rate, 'links': links,
            'load_average': list(os.getloadavg()), 'work_dir': str(work),
            'ok': all(link['gaps_over_3_samples_software'] == 0
                      and link['operator_rearms'] == 0
                      and link['param_bursts_passed'] == len(link['param_bursts'])
                      for link in links)}


def table(report: dict[str, Any]) -> str:
    """The README's rows: one per link."""
    rows = ['| link | io | rt | gaps > 3 samples: all / host / software | host stalls > 3 '
            'samples (longest) | late | gap max | gap after a join p99 / max | param bursts '
            'passed | balance held | re-arms | joined / seen | hogs CPU |',
            '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for link in report['links']:
        io = link.get('io', 'thread')
        rows.append(
            f"| {link['via']} | {io + (' in_loop' if link.get('control') == 'in_loop' else '')}"
            f" | {link['rt']} | "
            f"{link['gaps_over_3_samples']} / "
            f"{link['gaps_over_3_samples_host']} / {link['gaps_over_3_samples_software']} | "
            f"{link['host_stalls_over_3_samples']} ({link['host_stall_max_ms']:.1f} ms) | "
            f"{link['late_samples']} | {link['gap_max_ms']:.1f} ms | "
            f"{_periods(link['join_gap_p99_periods'])} / "
            f"{_periods(link['join_gap_max_periods'])} | "
            f"{link['param_bursts_passed']} of {len(link['param_bursts'])} | "
            f"{link['balance_held_pct']:.1f} % | {link['operator_rearms']} | "
            f"{link['participants_joined']} / {link['discovery_joined']} | "
            f"{', '.join(f'{s:.2f}' for s in link['hog_cpu_share'])} |")
    return '\n'.join(rows)


def _periods(value: float | None) -> str:
    return 'none' if value is None else f'{value:.1f} periods'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='stress', description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=300.0, help='s per link')
    parser.add_argument('--via', default='serial,can', help='links, comma-separated, in turn')
    parser.add_argument('--rt', choices=sorted(RT_MODES), default='all')
    parser.add_argument('--hogs', type=int, default=os.cpu_count() or 1,
                        help='busy processes at normal priority (default: one per core)')
    parser.add_argument('--churn-period', type=float, default=1.0,
                        help='s between participants joining the domain')
    parser.add_argument('--executor', choices=('single_threaded', 'events'),
                        default='events',
                        help="the driver's and the controller's rclpy executor")
    parser.add_argument('--io', default='thread',
                        help='modes, comma-separated, each link in each: thread, process '
                        '(driver.io, the topic loop), in_loop (the process with the law in it)')
    parser.add_argument('--rate', type=float, help='timing.sample_rate_hz of every process')
    parser.add_argument('--param-bursts', type=int, default=0,
                        help='bursts of parameter readers of driver_node in the window')
    parser.add_argument('--burst-size', type=int, default=20, help='readers per burst')
    parser.add_argument('--json', help='write the report here too')
    parser.add_argument('--results', type=Path,
                        help='also write the generated page stress.md (and its JSON) here')
    parser.add_argument('--work-dir')
    parser.add_argument('--churn-domain', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--read-parameters', type=int, metavar='DOMAIN', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.churn_domain is not None:
        return churn(args.churn_domain, args.churn_period)
    if args.read_parameters is not None:
        return read_parameters(args.read_parameters, '/driver_node')
    vias = tuple(v.strip() for v in args.via.split(','))
    if set(vias) - {'serial', 'can'} or not vias:
        parser.error(f'--via: use serial and/or can, got {args.via!r}')
    ios = tuple(v.strip() for v in args.io.split(','))
    if set(ios) - {'thread', 'process', 'in_loop'} or not ios:
        parser.error(f'--io: use thread, process and/or in_loop, got {args.io!r}')
    if args.duration < 5.0 or args.churn_period <= 0.1 or args.hogs < 0:
        parser.error('need --duration >= 5 s, --churn-period > 0.1 s and --hogs >= 0')
    if args.param_bursts < 0 or args.burst_size < 1:
        parser.error('need --param-bursts >= 0 and --burst-size >= 1')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='stress-'))
    report = run_stress(vias, args.rt, args.duration, args.hogs, args.churn_period, work,
                        executor=args.executor, ios=ios, rate=args.rate,
                        param_bursts=args.param_bursts, burst_size=args.burst_size)
    text = table(report)
    print(text)
    if args.results:
        from rotpend_ros.results import command_line, publish
        summary = {k: v for k, v in report.items() if k != 'links'}
        summary['links'] = [{k: v for k, v in link.items() if k not in ('minutes', 'join_times')}
                            for link in report['links']]
        page = publish(args.results, 'stress',
                       'Stress: a loaded host and a busy DDS domain (make stress)',
                       command_line('stress', argv), summary, text)
        print(f'results page {page}')
    emit_report(report, args.json)
    return 0 if report['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
