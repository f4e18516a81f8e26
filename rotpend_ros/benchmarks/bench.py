"""`make bench`: real-time figures of every loop, side by side with a bare rclpy baseline.

One run measures, on this machine and under its current load (printed):

* baseline: a minimal two-process rclpy ping-pong written here (JointState out, Float64 back,
  the loop's QoS, EventsExecutor, paced by a steady-clock rclpy timer like simulator_node);
* simulator_node <-> controller_node in real time and in lockstep;
* device_emulator <-> driver_node <-> controller_node over a serial pty and over slcan, with
  driver.io thread and process (the rig process: a CPU row of its own);
* the core without ROS: controller update, simulator sample, closed-loop real-time factor and
  Monte-Carlo draws/s, reference models against rotpend_ros.core.compiled side by side;
* the wire-protocol figures of tools/bench_wire.py (full run only);
* simulated rigs per host at 500 Hz (bench_rigs_per_host's sweep): N = 1, 2, 4 ... up to the
  first N a rig holds less than 99.9 % of its samples on time, a process per node and every
  rig in one rigs_node process (``--quick``: N = 1, one rigs_node, a 2 s window).

Every process path is started by testing/emulated_rig.EmulatedRig (the baseline by itself)
and observed by one in-process subscriber (testing/observer.Recorder: deep best-effort
queues, the EventsExecutor, the diagnostics history) over the same window: rate, missing
and late samples and period jitter from the joint_states stamps, round trip as command
receive minus state receive; CPU % per process from /proc.  Prints a table
and writes JSON and a PNG of the round-trip distributions.  Nothing is asserted: the figures
are for ratios measured in one run (the machine is shared).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence, TYPE_CHECKING

import numpy as np

from rotpend_ros.core.topics import JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.compiled.loop import run_closed_loop_fast
from rotpend_ros.core.compiled.montecarlo import monte_carlo_batched
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.studies.executor import Executor
from rotpend_ros.core.studies.montecarlo import monte_carlo
from rotpend_ros.results import command_line, publish
from rotpend_ros.ros.paths import SOURCE_ROOT

if TYPE_CHECKING:  # rclpy only where a process path runs (--no-ros: the core figures alone)
    from rotpend_ros.testing.observer import Recorder

RIGS = ('furuta', 'double_parallel_strong', 'double_serial')
RATES = (500.0, 1000.0)
CLK_TCK = os.sysconf('SC_CLK_TCK')


def percentiles_us(samples: Sequence[float]) -> dict[str, float | None]:
    """p50 / p99 / max of durations in s, as us."""
    if not len(samples):
        return {'p50_us': None, 'p99_us': None, 'max_us': None}
    a = np.asarray(samples) * 1e6
    return {'p50_us': round(float(np.percentile(a, 50)), 1),
            'p99_us': round(float(np.percentile(a, 99)), 1), 'max_us': round(float(a.max()), 1)}


# --- core, without ROS ---------------------------------------------------------------------

def closed_loop_figures(cfg: RigConfig, fast: bool, duration: float,
                        x0: np.ndarray | None) -> dict[str, Any]:
    """Controller update and simulator sample times, real-time factor of a closed loop."""
    rig = cfg.rig()
    controller = cfg.controller_core(rig)
    if fast:
        controller = FastSwitchingController.from_controller(controller)
    controller.enable(True)
    sim = cfg.plant_simulator(x0, FastRig.from_rig(rig) if fast else rig)
    update, sample = [], []
    clock = time.perf_counter
    start = clock()
    for _ in range(int(round(duration / sim.dt))):
        a = clock()
        s = sim.sample()
        measured = np.concatenate([s.position, s.velocity])
        b = clock()
        volts = controller.update(measured, sim.dt)
        c = clock()
        sim.advance(sim.accept(volts))
        d = clock()
        update.append(c - b)
        sample.append((b - a) + (d - c))
    wall = clock() - start
    out = {'real_time_factor': round(duration / wall, 2),
           'controller_update': percentiles_us(update),
           'simulator_sample': percentiles_us(sample), 'final_mode': controller.mode.value}
    if fast:  # the study loop itself on floats (core/compiled/loop.py), untimed inside
        controller = FastSwitchingController.from_controller(cfg.controller_core(rig))
        controller.enable(True)
        sim = cfg.plant_simulator(x0, FastRig.from_rig(rig))
        start = clock()
        run_closed_loop_fast(sim, controller, duration)
        out['float_loop_real_time_factor'] = round(duration / (clock() - start), 2)
    return out


def core_figures(quick: bool, config_dir: Path) -> dict[str, Any]:
    """Per rig and rate: reference and fast core side by side; Monte-Carlo draws/s."""
    out: dict[str, Any] = {}
    started = time.perf_counter()
    kernels.warm_up()  # numba: compiled once per machine, then loaded from its cache
    out['kernel_warm_up_s'] = round(time.perf_counter() - started, 2)
    duration = 1.0 if quick else 5.0
    for name in RIGS[:1] if quick else RIGS:
        for rate in RATES[1:] if quick else RATES:
            cfg = RigConfig.from_file(config_dir / f'{name}.yaml',
                                      {'timing.sample_rate_hz': rate})
            # The serial rig's swing-up plan takes seconds to make (then cached on disk):
            # the quick form starts it near upright, where the balance law runs.
            x0 = (np.array([0.0, 0.05, -0.04, 0.0, 0.0, 0.0])
                  if quick and name == 'double_serial' else None)
            out[f'{name}@{rate:g}'] = {
                impl: closed_loop_figures(cfg, impl == 'fast', duration, x0)
                for impl in ('reference', 'fast')}
    cfg = RigConfig.from_file(config_dir / 'furuta.yaml')
    draws, seconds = (10, 2.0) if quick else (100, 10.0)
    start = time.perf_counter()
    monte_carlo(cfg, draws=2 if not quick else 1, duration=seconds,
                executor=Executor(workers=1, progress=False))
    ref_wall = (time.perf_counter() - start) / (2 if not quick else 1)
    start = time.perf_counter()
    monte_carlo_batched(cfg, draws=draws, duration=seconds)
    fast_wall = time.perf_counter() - start
    out['montecarlo'] = {'rig': 'furuta', 'draw_s': seconds, 'rate_hz': cfg.dt ** -1,
                         'reference_draws_per_s': round(1.0 / ref_wall, 3),
                         'batched_draws': draws, 'batched_wall_s': round(fast_wall, 2),
                         'batched_draws_per_s': round(draws / fast_wall, 2)}
    return out


# --- the baseline processes ------------------------------------------------------------------

def run_role(role: str, rate: float, out: Path | None) -> int:
    """``ping``: JointState at ``rate`` from a steady-clock timer, round trips on Float64;
    ``pong``: one Float64 per JointState.  Both until SIGINT; ping writes its round trips
    (monotonic receive time, round trip s) and tick times (monotonic) to ``out``."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from rotpend_ros.ros.contract import SENSOR_QOS, STATE_PUB_QOS
    from rotpend_ros.ros.dds import default_to_udp
    from rotpend_ros.ros.runtime import make_executor, StopRequest

    default_to_udp()  # the nodes' transport: like with like
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = StopRequest()
    node = Node(f'bench_{role}')
    trips: list[tuple[float, float]] = []
    ticks: list[float] = []
    if role == 'pong':
        pub = node.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        reply = Float64()
        node.create_subscription(JointState, JOINT_STATES, lambda m: pub.publish(reply),
                                 SENSOR_QOS)
    else:
        pub = node.create_publisher(JointState, JOINT_STATES, STATE_PUB_QOS)
        state = {'at': 0.0, 'waiting': False}

        def tick() -> None:
            msg = JointState()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.name = ['arm', 'pendulum']
            msg.position = [0.0, math.pi]
            msg.velocity = [0.0, 0.0]
            msg.effort = [0.0, 0.0]
            state['at'] = time.perf_counter()
            state['waiting'] = True
            ticks.append(time.monotonic())
            pub.publish(msg)

        def on_reply(msg: Float64) -> None:
            if state['waiting']:
                trips.append((time.monotonic(), time.perf_counter() - state['at']))
                state['waiting'] = False

        node.create_subscription(Float64, MOTOR_COMMAND, on_reply, SENSOR_QOS)
        node.create_timer(1.0 / rate, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    executor = make_executor('events')
    executor.add_node(node)
    try:
        while not stop.requested:
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if out is not None:
        out.write_text(json.dumps({'trips': trips, 'ticks': ticks}))
    return 0


# --- measuring process paths -----------------------------------------------------------------

def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def counter_rate(diagnostics: list[tuple[float, str, dict[str, str]]], name_part: str,
                 key: str, t0: float, t1: float) -> float | None:
    """Rate (1/s) of a node's own diagnostic counter ``key`` between ``t0`` and ``t1``; the
    points before a reset of the counter (the simulator's ``reset`` zeroes its samples) do not
    count."""
    points: list[tuple[float, float]] = []
    for at, name, v in diagnostics:
        if name_part in name and key in v and t0 - 1.5 <= at <= t1 + 1.5:
            if points and float(v[key]) < points[-1][1]:
                points = []  # the counter started again
            points.append((at, float(v[key])))
    if len(points) < 2 or points[-1][0] <= points[0][0]:
        return None
    return round((points[-1][1] - points[0][1]) / (points[-1][0] - points[0][0]), 1)


def observe(obs: Recorder, procs: dict[str, int], rate: float, window: float,
            lockstep: bool = False) -> dict[str, Any]:
    """The loop's figures over the next ``window`` seconds, as ``obs`` sees the topics."""
    cpu, t0, t1 = cpu_window(procs, window)
    return {'cpu_percent': cpu, **stream_figures(obs, obs.namespaces[0], rate, t0, t1,
                                                 lockstep)}


def cpu_window(procs: dict[str, int], window: float) -> tuple[dict[str, float], float, float]:
    """Wait ``window`` s (the observer records meanwhile); CPU % of each process over it and
    the window's monotonic start and end."""
    cpu0 = {name: cpu_seconds(pid) for name, pid in procs.items()}
    t0 = time.monotonic()
    threading.Event().wait(window)
    t1 = time.monotonic()
    cpu = {name: round(100.0 * (cpu_seconds(pid) - cpu0[name]) / (t1 - t0), 1)
           for name, pid in procs.items()}
    return cpu, t0, t1


def stream_figures(obs: Recorder, namespace: str, rate: float, t0: float, t1: float,
                   lockstep: bool = False) -> dict[str, Any]:
    """The figures of one rig's topics (``namespace`` of ``obs``) between ``t0`` and ``t1``."""
    period = 1.0 / rate
    with obs.lock:
        seen = obs.recordings[namespace]
        rx, stamps = np.asarray(seen.state_rx), np.asarray(seen.state_t)
        crx = np.asarray(seen.command_rx)
    keep = (rx >= t0) & (rx <= t1)
    rx, stamps = rx[keep], stamps[keep]
    crx = crx[(crx >= t0) & (crx <= t1)]
    out: dict[str, Any] = {'received': int(len(rx)), 'window': (t0, t1)}
    if len(rx) < 2:
        return out
    if lockstep:  # stamps are simulated time: samples advanced per wall second
        out['samples_per_s'] = round((stamps[-1] - stamps[0]) / period / (t1 - t0), 1)
        return out
    stamps = np.unique(stamps)  # a re-sent sample counts once
    gaps = np.diff(stamps)
    span = stamps[-1] - stamps[0]
    trips = round_trips(rx, crx)
    out.update({
        'achieved_rate_hz': round((len(stamps) - 1) / span, 1),
        'missing_percent': round(100.0 * (1.0 - len(stamps) / (span / period + 1.0)), 2),
        'late_percent': round(100.0 * float(np.mean(gaps > 1.5 * period)), 2),
        'period_jitter_p99_ms': round(float(np.percentile(np.abs(gaps - period), 99)) * 1e3,
                                      3),
        'observed_round_trip': {k.replace('_us', '_ms'): None if v is None
                                else round(v / 1e3, 3) for k, v in percentiles_us(trips).items()},
        'round_trips_ms': [round(t * 1e3, 4) for t in trips],
        # samples due in the window whose command came back before the next sample
        'on_time_percent': round(100.0 * len(trips) / (span / period + 1.0), 3),
    })
    return out


def round_trips(state_rx: np.ndarray, command_rx: np.ndarray) -> np.ndarray:
    """For each sample, the first command received after it and before the next sample, s."""
    k = np.searchsorted(command_rx, state_rx, side='right')
    ok = k < len(command_rx)
    nxt = np.append(state_rx[1:], np.inf)
    trips = command_rx[np.minimum(k, len(command_rx) - 1)] - state_rx
    return trips[ok & (command_rx[np.minimum(k, len(command_rx) - 1)] < nxt)]


class Paths:
    """Starts each process path in a fresh DDS domain and observes it."""

    def __init__(self, install: Path, plant: str, window: float, log_dir: Path) -> None:
        from rotpend_ros.testing.processes import installed_config
        self.install = install
        self.config = installed_config(install, plant)
        self.window = window
        self.log_dir = log_dir
        from rotpend_ros.testing.processes import default_domain_id
        # One domain for the whole bench (ROS_DOMAIN_ID, else from the pid): the paths run
        # one after the other, each stopped before the next starts.
        self.domain = default_domain_id()

    def _env(self) -> dict[str, str]:
        from rotpend_ros.testing.processes import ros_env
        os.environ['ROS_DOMAIN_ID'] = str(self.domain)
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        return ros_env(self.install, self.domain)

    def _run(self, start: Callable[[dict[str, str]], Any], rate: float,
             lockstep: bool = False, attempts: int = 1) -> tuple[dict[str, Any], Any]:
        """``start(env)`` gives the started processes (an EmulatedRig, or the baseline's
        :class:`PingPong`: ``children``, ``arm(observer, attempts=)``, ``close()``); one
        observer arms it (services) as make demo does and records the window. Returns the
        figures and the stopped rig."""
        from rotpend_ros.testing.observer import Recorder
        env = self._env()
        obs = Recorder(domain_id=self.domain, depth=1000, executor='events',
                       diagnostics_history=True)
        rig = start(env)
        try:
            rig.arm(obs, attempts=attempts)
            obs.wait_flowing(200, 30.0)
            pids = {k: p.popen.pid for k, p in rig.children.items()}
            if 'driver' in pids:  # driver.io process: its rig process is a CPU of its own
                from rotpend_ros.campaigns.stress import rig_process_of
                rig_pid = rig_process_of(pids['driver'])
                if rig_pid is not None:
                    pids['rig_process'] = rig_pid
            result = observe(obs, pids, rate, self.window, lockstep)
            with obs.lock:
                result['diagnostics'] = list(obs.data.diagnostics_history)
        finally:
            codes = rig.close()
            obs.close()
        result['exit_codes'] = codes
        return result, rig

    def _rig(self, name: str, setup: Any) -> Any:
        """An EmulatedRig of ``setup`` started from the install tree."""
        from rotpend_ros.testing.emulated_rig import EmulatedRig
        setup.install = str(self.install)
        return EmulatedRig(setup, self.log_dir / name, self.domain).start()

    def baseline(self, rate: float) -> dict[str, Any]:
        """The bare two-process ping-pong."""
        from rotpend_ros.testing.processes import NodeProcess
        trips_file = self.log_dir / f'ping_{rate:g}.json'

        def start(env: dict[str, str]) -> PingPong:
            me = [sys.executable, '-m', 'rotpend_ros.benchmarks.bench', '--role']
            return PingPong({
                'pong': NodeProcess([*me, 'pong'], env, self.log_dir / 'pong.log'),
                'ping': NodeProcess([*me, 'ping', '--rate', str(rate), '--trips',
                                     str(trips_file)], env, self.log_dir / 'ping.log')})

        out, _ = self._run(start, rate)
        out.pop('diagnostics')
        t0, t1 = out['window']
        saved = json.loads(trips_file.read_text()) if trips_file.exists() else {}
        trips = [t for at, t in saved.get('trips', []) if t0 <= at <= t1]
        ticks = [at for at in saved.get('ticks', []) if t0 <= at <= t1]
        # The pinger's own round trips (publish to reply, as simulator_node measures its own).
        out['inner_round_trip'] = {k.replace('_us', '_ms'): None if v is None
                                   else round(v / 1e3, 3)
                                   for k, v in percentiles_us(trips).items()}
        out['source_rate_hz'] = round(len(ticks) / (t1 - t0), 1)
        return out

    def simulator(self, rate: float, lockstep: bool = False, compiled: bool = True
                  ) -> dict[str, Any]:
        """simulator_node + controller_node (the controller enabled after a reset);
        ``compiled`` False: both nodes on the reference models (the before of core/compiled)."""
        from rotpend_ros.testing.emulated_rig import EmulatedRigSetup
        params: dict[str, Any] = {'timing.sample_rate_hz': rate, 'controller.autostart': False}
        if lockstep:
            params['simulator.lockstep'] = True
        if not compiled:
            params.update({'simulator.compiled': False, 'controller.compiled': False})
        setup = EmulatedRigSetup(via='sim', config=str(self.config), params=params)
        out, _ = self._run(lambda env: self._rig(f'sim_{rate:g}', setup), rate, lockstep)
        return inner_figures(out, 'simulator_node', 'samples')

    def driver(self, via: str, rate: float, io: str = 'thread') -> dict[str, Any]:
        """device_emulator + driver_node + controller_node over a pty pair (``io``:
        driver.io; process: the link in the rig process, its CPU a row of its own)."""
        from rotpend_ros.testing.emulated_rig import EmulatedRigSetup, hil_summary
        # The device paces the loop and reads only the params file: the rate goes in there.
        config = params_at_rate(self.config, rate, self.log_dir / f'{via}_{rate:g}.yaml')
        setup = EmulatedRigSetup(via=via, config=str(config),
                                 params={'controller.autostart': False, 'driver.io': io})
        # a fault a loaded machine latched meanwhile is cleared and the arming tried again
        out, rig = self._run(lambda env: self._rig(f'{via}_{io}_{rate:g}', setup), rate,
                             attempts=3)
        latest = {name: v for _, name, v in out['diagnostics']}
        out = inner_figures(out, 'driver_node', 'feedback_received')
        out['device'] = hil_summary(latest, rig)
        return out


class PingPong:
    """The baseline's two processes as :meth:`Paths._run` takes a rig: nothing to arm (the
    pinger starts at once)."""

    def __init__(self, children: dict[str, Any]) -> None:
        self.children = children

    def arm(self, observer: Any, attempts: int = 1) -> str:
        """Nothing: the loop runs from the start."""
        return ''

    def close(self) -> dict[str, int]:
        """Stop both; their exit codes."""
        return {name: p.stop() for name, p in self.children.items()}


def params_at_rate(source: Path | Sequence[Path], rate: float, out: Path) -> Path:
    """``source`` (a params file, or files layered in order: a rig's, then its hardware file)
    with ``timing.sample_rate_hz`` set to ``rate``, written to ``out`` as one file; the files
    need not set the rate themselves (the schema's default applies)."""
    from rotpend_ros.core.config import read_params_files
    from rotpend_ros.core.identification.study import write_params_file
    sources = [source] if isinstance(source, (str, Path)) else list(source)
    write_params_file({**read_params_files(sources), 'timing.sample_rate_hz': rate}, out,
                      f'{" + ".join(Path(s).name for s in sources)} at {rate:g} Hz (bench)')
    return out


def rigs_per_host(install: Path, quick: bool, logs: Path) -> dict[str, Any]:
    """The rigs-per-host row: bench_rigs_per_host's sweep at 500 Hz (quick: N = 1 in one
    rigs_node over 2 s), or the error that stopped it."""
    from rotpend_ros.benchmarks import bench_rigs_per_host  # it imports this module
    started = time.monotonic()
    try:
        out = bench_rigs_per_host.sweep(
            install, ('one_process',) if quick else bench_rigs_per_host.MODES, 500.0,
            2.0 if quick else 10.0, 1 if quick else 16, 99.9, logs)
    except (TimeoutError, RuntimeError, OSError) as err:
        print(f'bench: rigs per host: {err}', file=sys.stderr)
        out = {'error': str(err)}
    out['elapsed_s'] = round(time.monotonic() - started, 1)
    return out


def inner_figures(out: dict[str, Any], node: str, counter: str) -> dict[str, Any]:
    """The node's own round trip (its last diagnostics) and sample rate (its counter)."""
    diagnostics = out.pop('diagnostics')
    t0, t1 = out['window']
    last = next((v for at, name, v in reversed(diagnostics) if node in name), {})
    out['inner_round_trip'] = {'p50_ms': _num(last.get('round_trip_p50_ms')),
                               'p99_ms': _num(last.get('round_trip_p99_ms'))}
    out['source_rate_hz'] = counter_rate(diagnostics, node, counter, t0, t1)
    return out


def _num(text: str | None) -> float | None:
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return None if math.isnan(value) else value


# --- report ----------------------------------------------------------------------------------

def ratio(value: float | None, base: float | None) -> str:
    """value / base as 'x.xx x', or '-'."""
    if value is None or base is None or base == 0:
        return '-'
    return f'{value / base:.2f}x'


def print_table(results: dict[str, Any]) -> str:
    """The human table: process paths against the baseline, then the core; printed, and
    returned as text."""
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        _print_table(results)
    print(buffer.getvalue(), end='')
    return buffer.getvalue()


def _print_table(results: dict[str, Any]) -> None:
    print(f"rotpend_ros bench ({'quick' if results['quick'] else 'full'}), load average "
          f"{results['load_average']} on {os.cpu_count()} cores")
    paths = results.get('paths', {})
    head = ['path', 'node Hz', 'seen Hz', 'miss %', 'late %', 'jit99 ms', 'rtt50 ms',
            'rtt99 ms', 'rate/base', 'rtt50/base', 'rtt99/base', 'seen rtt 50/99/max ms',
            'CPU % per process']
    print(' '.join(f'{h:>10s}' if 0 < i < 11 else f'{h:15s}' for i, h in enumerate(head)))
    for key, r in paths.items():
        if 'samples_per_s' in r or 'achieved_rate_hz' not in r:
            continue
        base = paths.get(f"baseline@{key.rsplit('@', 1)[1]}", {})
        inner, binner = r.get('inner_round_trip', {}), base.get('inner_round_trip', {})
        seen = r.get('observed_round_trip', {})
        cells = [key, r.get('source_rate_hz'), r['achieved_rate_hz'], r['missing_percent'],
                 r['late_percent'], r['period_jitter_p99_ms'], inner.get('p50_ms'),
                 inner.get('p99_ms'), ratio(r.get('source_rate_hz'), base.get('source_rate_hz')),
                 ratio(inner.get('p50_ms'), binner.get('p50_ms')),
                 ratio(inner.get('p99_ms'), binner.get('p99_ms')),
                 f"{seen.get('p50_ms')}/{seen.get('p99_ms')}/{seen.get('max_ms')}",
                 ' '.join(f'{k.split("_")[0]} {v:g}' for k, v in r['cpu_percent'].items())]
        print(' '.join(f'{c!s:>10s}' if 0 < i < 11 else f'{c!s:15s}'
                       for i, c in enumerate(cells)))
    for key, r in paths.items():
        if 'error' in r:
            print(f"{key}: not measured: {r['error']}")
    for key, r in paths.items():
        if 'samples_per_s' in r:
            rate = key.rsplit('@', 1)[1]
            inner = paths.get(f'baseline@{rate}', {}).get('inner_round_trip', {}).get('p50_ms')
            bound = 1e3 / inner if inner else None
            print(f"{key}: {r['samples_per_s']} samples/s; baseline bound 1/p50 = "
                  f"{bound and round(bound)} samples/s ({ratio(r['samples_per_s'], bound)})")
    rigs = results.get('rigs_per_host')
    if rigs is not None:
        from rotpend_ros.benchmarks import bench_rigs_per_host
        print('simulated rigs per host (bench_rigs_per_host):')
        print(f"not measured: {rigs['error']}" if 'error' in rigs
              else bench_rigs_per_host.table(rigs))
    core = results.get('core', {})
    print(f"{'core (no ROS)':28s} {'ctl p50 us':>10s} {'ctl p99 us':>10s} {'sim p50 us':>10s} "
          f"{'sim p99 us':>10s} {'x real time':>11s}")
    for key, r in core.items():
        if not isinstance(r, dict) or key == 'montecarlo':
            continue
        for impl, f in r.items():
            print(f"{key + ' ' + impl:28s} {f['controller_update']['p50_us']!s:>10s} "
                  f"{f['controller_update']['p99_us']!s:>10s} "
                  f"{f['simulator_sample']['p50_us']!s:>10s} "
                  f"{f['simulator_sample']['p99_us']!s:>10s} {f['real_time_factor']!s:>11s}")
        loop = r['fast'].get('float_loop_real_time_factor')
        print(f"{'':28s} fast/reference real-time factor: "
              f"{ratio(r['fast']['real_time_factor'], r['reference']['real_time_factor'])}; "
              f"the float study loop: {loop}x real time "
              f"({ratio(loop, r['reference']['real_time_factor'])})")
    print(f"numba kernels compiled or loaded from cache in {core.get('kernel_warm_up_s')} s")
    mc = core.get('montecarlo')
    if mc:
        print(f"Monte-Carlo ({mc['rig']}, {mc['draw_s']:g} s draws at {mc['rate_hz']:g} Hz): "
              f"reference {mc['reference_draws_per_s']} draws/s, batched "
              f"{mc['batched_draws_per_s']} draws/s ({mc['batched_draws']} draws in "
              f"{mc['batched_wall_s']} s; "
              f"{ratio(mc['batched_draws_per_s'], mc['reference_draws_per_s'])})")


def plot(results: dict[str, Any], path: Path) -> None:
    """Round-trip distributions (empirical CDFs) of every real-time path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for key, r in results.get('paths', {}).items():
        trips = np.sort(np.asarray(r.get('round_trips_ms', [])))
        if len(trips):
            ax.plot(trips, np.linspace(0.0, 1.0, len(trips)), label=key,
                    linestyle='--' if key.startswith('baseline') else '-')
    if ax.lines:
        ax.set_xscale('log')
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, 'no process paths measured (--no-ros)', ha='center',
                transform=ax.transAxes)
    ax.set_xlabel('round trip, joint_states received to motor_command received (ms)')
    ax.set_ylabel('fraction of samples')
    ax.set_title(f"rotpend_ros bench, load {results['load_average']}")
    ax.grid(True, which='both', alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the bench (or one baseline role), print the table, write JSON and PNG."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--install', type=Path, default=Path('.ws/install'),
                    help='colcon install base containing rotpend_ros')
    ap.add_argument('--quick', action='store_true', help='short windows, 1 kHz only (CI)')
    ap.add_argument('--no-ros', action='store_true', help='core figures only')
    ap.add_argument('--plant', default='furuta', help='rig of the process paths')
    ap.add_argument('--out', type=Path, default=Path('out/bench.json'))
    ap.add_argument('--png', type=Path, default=Path('out/bench.png'))
    ap.add_argument('--results', type=Path, help='also write the generated results page '
                    'bench.md (and bench.json) into this directory (make bench: doc/results)')
    ap.add_argument('--role', choices=['ping', 'pong'], help=argparse.SUPPRESS)
    ap.add_argument('--rate', type=float, default=1000.0, help=argparse.SUPPRESS)
    ap.add_argument('--trips', type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.role:
        return run_role(a.role, a.rate, a.trips)
    install = a.install.resolve()
    if not a.no_ros and not (install / 'rotpend_ros').is_dir():
        print(f'bench: no rotpend_ros install under {install} (run `make build`, or pass '
              '--install, or --no-ros)', file=sys.stderr)
        return 1
    load = [round(v, 2) for v in os.getloadavg()]
    results: dict[str, Any] = {'quick': a.quick, 'load_average': load}
    config_dir = SOURCE_ROOT / 'config'
    if not config_dir.is_dir():  # installed: the configs are in share/
        from rotpend_ros.testing.processes import installed_config
        config_dir = installed_config(install, 'furuta').parent
    started = time.monotonic()
    if not a.no_ros:
        with tempfile.TemporaryDirectory(prefix='rotpend_bench_') as tmp:
            paths = Paths(install, a.plant, 2.0 if a.quick else 20.0, Path(tmp))
            runs: dict[str, Any] = {}
            rates = RATES[1:] if a.quick else RATES
            for rate in rates:
                jobs = [('baseline', lambda: paths.baseline(rate)),
                        ('sim', lambda: paths.simulator(rate))]
                if not a.quick:  # the nodes on the reference models, in the same run
                    jobs.append(('sim_reference', lambda: paths.simulator(rate, compiled=False)))
                jobs += [(via if io == 'thread' else f'{via}_process',
                          lambda via=via, io=io: paths.driver(via, rate, io))
                         for via in (() if a.quick else ('serial', 'can'))
                         for io in ('thread', 'process')]
                jobs.append(('lockstep', lambda: paths.simulator(rate, lockstep=True)))
                for name, job in jobs:
                    try:
                        runs[f'{name}@{rate:g}'] = job()
                    except (TimeoutError, RuntimeError, OSError) as err:  # one path failing
                        print(f'bench: {name}@{rate:g}: {err}', file=sys.stderr)
                        runs[f'{name}@{rate:g}'] = {'error': str(err)}
            results['paths'] = runs
            results['rigs_per_host'] = rigs_per_host(install, a.quick, Path(tmp))
    results['paths_elapsed_s'] = round(time.monotonic() - started, 1)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1))  # kept should the core part fail
    started = time.monotonic()
    results['core'] = core_figures(a.quick, config_dir)
    results['core_elapsed_s'] = round(time.monotonic() - started, 1)
    if not a.quick:
        from rotpend_ros.benchmarks import bench_wire
        print('wire protocol (tools/bench_wire.py):')
        bench_wire.main(['--frames', '20000', '--pings', '1000'])
    text = print_table(results)
    if a.results:
        page = publish(a.results, 'bench_quick' if a.quick else 'bench',
                       f"Real-time loops and the core (make bench{' --quick' if a.quick else ''})",
                       command_line('bench', argv),
                       results, text)
        print(f'results page {page}')
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1))
    plot(results, a.png)
    print(f'figures written to {a.out} and {a.png}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
