"""SIGKILL safety measured at the device: ``python -m rotpend_ros.campaigns.kill [--trials N]
[--via serial|can] [--control topic|in_loop] [--out FILE] [--results DIR]`` (``make kill``).

The emulated board, driver_node with ``driver.io: process`` (and controller_node with
``--control topic``) at the rig's configured rate and the real command watchdog. ``--trials``
times each, alternating, while the pendulum balances:

* **driver_node SIGKILLed**: the time from the kill to the first zero on the wire (a Command
  disabled or with a zero set-point, or the board's own watchdog trip, whichever comes first,
  from the emulator's wire log: CLOCK_MONOTONIC arrival times, this process's clock); the
  bound is ``driver.watchdog_timeout`` + one sample period; and the rig process gone within
  1 s (no orphan).
* **the rig process SIGKILLed**: driver_node's own time from the kill to its report of the
  fault (``rig_end_reported_at_s`` in its diagnostics: the error logged and /diagnostics
  published), bound 0.1 s, and the board's watchdog trip (the amplifier zeroed with nobody
  driving the link).

Between two kills a hand settles the fallen pendulum (the emulator's ``settle``: calibration
needs the rig at rest) and driver_node starts again.

The host's own stalls are measured over the run (benchmarks/host_latency.StallMeter: one
SCHED_FIFO 99 probe per CPU) and each trial's figure is judged against its bound plus the
host's stalled time inside the measured interval. A balance that a timing fault ends is armed
again only as :func:`rotpend_ros.testing.emulated_rig.arm_and_balance` does, and the re-arm
is kept in the report with the host's stalled time in its window. Exit 0 when every trial
held its bound, 1 otherwise.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

NAME = 'kill'
TITLE = 'SIGKILL of driver_node and of the rig process, measured at the device'
#: driver_node's report of a dead rig process, s
REPORT_BOUND_S = 0.1
#: the hand on the fallen pendulum before driver_node starts again, s
SETTLE_S = 5.0
#: starts of driver_node that may fail to balance in a row before the campaign stops
SETUP_ATTEMPTS = 3


@dataclass
class Trial:
    """One SIGKILL and what the device and driver_node saw."""

    target: str
    killed_at: float
    figure_s: float | None = None
    bound_s: float = 0.0
    stalled_s: float = 0.0
    watchdog_trip_s: float | None = None
    orphan: bool = False
    note: str = ''

    @property
    def held(self) -> bool:
        """The figure within its bound plus the host's stall inside it (and no orphan)."""
        return (self.figure_s is not None and self.figure_s <= self.bound_s + self.stalled_s
                and not self.orphan and (self.target != 'rig_process'
                                         or self.watchdog_trip_s is not None))

    def row(self) -> dict[str, Any]:
        return {'target': self.target, 'figure_ms': _ms(self.figure_s),
                'bound_ms': _ms(self.bound_s), 'host_stalled_ms': _ms(self.stalled_s),
                'board_watchdog_trip_ms': _ms(self.watchdog_trip_s), 'orphan': self.orphan,
                'held': self.held, 'note': self.note}


@dataclass
class Campaign:
    """The rig, its observer and the figures so far."""

    rig: Any
    observer: Any
    dt: float
    watchdog_s: float
    trials: list[Trial] = field(default_factory=list)
    rearms: list[dict[str, Any]] = field(default_factory=list)
    starts: int = 0
    #: before each kill: the ring's lost records, the rig's real-time warning, whether the
    #: rig process is driver_node's child
    checks: list[dict[str, Any]] = field(default_factory=list)
    #: starts that did not reach a balance (a fault before the kill), each started again
    setup_failures: list[dict[str, Any]] = field(default_factory=list)


def _ms(value: float | None) -> float | None:
    return None if value is None else round(value * 1e3, 2)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not open(f'/proc/{pid}/stat').read().split()[2] == 'Z'


def balance(c: Campaign, timeout_s: float = 30.0) -> float:
    """Wait until the driver is ready, arm and hold a balance for 1 s; the time it began
    (RuntimeError if it did not)."""
    from rotpend_ros.testing.emulated_rig import arm_and_balance, wait_driver_ready
    from rotpend_ros.testing.processes import wait_for
    ready, cleared = wait_driver_ready(c.observer, 60.0, commands=20)
    for reason in cleared:
        c.rearms.append({'when': 'start', 'reason': reason, 'window': [0.0, time.monotonic()]})
    if not ready:
        raise RuntimeError(f'driver not ready: {c.observer.driver_diag()}')
    # A driver_node started again hears the commander once discovery has matched them (the
    # observer may have heard it first): it arms only for a live commander.
    wait_for(lambda: int(c.observer.driver_diag().get('commands_received', 0) or 0) > 0,
             20.0, 0.05)
    run = arm_and_balance(c.observer, 1.0, timeout_s)
    for reason, window in zip(run.rearmed_after, run.rearm_windows):
        c.rearms.append({'when': 'balance', 'reason': reason, 'window': list(window)})
    if run.began is None:
        raise RuntimeError(f'no balance: {run.refused or c.observer.driver_diag()}')
    return run.began


def check_rig(c: Campaign) -> int:
    """The rig process's pid, and what the diagnostics say of it before a kill."""
    diag = c.observer.driver_diag()
    rig_pid, driver_pid = int(diag['rig_pid']), c.rig.children['driver'].popen.pid
    try:
        children = open(f'/proc/{driver_pid}/task/{driver_pid}/children').read().split()
    except OSError:
        children = []
    c.checks.append({'io': diag.get('io'), 'ring_lost': int(diag.get('ring_lost', -1)),
                     'ring_samples': int(diag.get('ring_samples', 0)),
                     'rig_rt_warning': diag.get('rig_rt_warning', ''),
                     'rig_is_child': str(rig_pid) in children})
    return rig_pid


def first_zero_after(rig: Any, t: float) -> float | None:
    """Arrival of the first zero on the wire after ``t``: a Command disabled or at 0, or the
    board's watchdog trip."""
    zero = next((cmd.t for cmd in rig.commands() if cmd.t > t and
                 (not cmd.enable or cmd.setpoint == 0)), None)
    trip = next((et for et, name, _ in rig.events() if name == 'watchdog_trip' and et > t),
                None)
    times = [v for v in (zero, trip) if v is not None]
    return min(times) if times else None


def kill_driver(c: Campaign) -> Trial:
    """SIGKILL driver_node while balancing; the zero at the device, the rig process gone."""
    from rotpend_ros.testing.processes import wait_for
    balance(c)
    rig_pid = check_rig(c)
    driver = c.rig.children['driver']
    trial = Trial('driver_node', time.monotonic(), bound_s=c.watchdog_s + c.dt)
    os.kill(driver.popen.pid, signal.SIGKILL)
    wait_for(lambda: first_zero_after(c.rig, trial.killed_at), 3.0, 0.01)
    zero = first_zero_after(c.rig, trial.killed_at)
    trial.figure_s = None if zero is None else zero - trial.killed_at
    trial.orphan = not wait_for(lambda: not _alive(rig_pid), 1.0, 0.01)
    trial.note = f'rig process {rig_pid} ' + ('still running' if trial.orphan else 'gone')
    driver.stop(signal.SIGTERM)
    return trial


def kill_rig(c: Campaign) -> Trial:
    """SIGKILL the rig process while balancing; driver_node's report, the board's watchdog."""
    from rotpend_ros.testing.processes import wait_for
    balance(c)
    rig_pid = check_rig(c)
    trial = Trial('rig_process', time.monotonic(), bound_s=REPORT_BOUND_S)
    os.kill(rig_pid, signal.SIGKILL)
    reported = wait_for(lambda: c.observer.driver_diag_after(trial.killed_at).get(
        'rig_end_reported_at_s'), 5.0, 0.01)
    if reported:
        trial.figure_s = float(reported) - trial.killed_at
    wait_for(lambda: any(name == 'watchdog_trip' and t > trial.killed_at
                         for t, name, _ in c.rig.events()), 3.0, 0.01)
    trip = next((t for t, name, _ in c.rig.events() if name == 'watchdog_trip'
                 and t > trial.killed_at), None)
    trial.watchdog_trip_s = None if trip is None else trip - trial.killed_at
    trial.note = str(c.observer.driver_diag().get('fault_reason', ''))[:80]
    c.rig.children['driver'].stop(signal.SIGTERM)
    return trial


def attempt(c: Campaign, kill: Any) -> Trial:
    """One kill, driver_node started again first unless this is the first; a start that does
    not balance (a fault latched before the kill: its reason and window are kept) is started
    again, at most SETUP_ATTEMPTS times in all."""
    for n in range(SETUP_ATTEMPTS):
        if c.trials or n:
            restart_driver(c)  # after the last kill nothing is started again
        t0 = time.monotonic()
        try:
            return kill(c)
        except RuntimeError as err:
            c.setup_failures.append({'reason': str(err)[:300], 'window': [t0, time.monotonic()]})
            c.rig.children['driver'].stop(signal.SIGTERM)
            print(f'start did not balance: {str(err)[:200]}', file=sys.stderr, flush=True)
    raise RuntimeError(f'{SETUP_ATTEMPTS} starts in a row did not balance: '
                       f"{c.setup_failures[-1]['reason']}")


def restart_driver(c: Campaign) -> None:
    """A hand stops the falling pendulum (the emulator's ``settle``: calibration needs the rig
    at rest), then driver_node starts again."""
    c.rig.children['emulator'].send(f'settle {SETTLE_S}')
    time.sleep(SETTLE_S + 0.5)  # the hand's time (plant time: the emulator runs in real time)
    c.observer.forget()
    c.rig.start_driver()
    c.starts += 1


def run(trials: int, via: str, control: str, work: Path) -> dict[str, Any]:
    """The campaign; its report (rows, summary)."""
    from rotpend_ros.benchmarks.host_latency import StallMeter
    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup
    from rotpend_ros.testing.observer import Recorder
    from rotpend_ros.testing.processes import default_domain_id, SOURCE_ROOT
    params = {'driver.io': 'process', 'controller.executor': 'single_threaded'}
    if control == 'in_loop':
        params['driver.control'] = 'in_loop'
    config = SOURCE_ROOT / 'config' / 'furuta.yaml'
    cfg = RigConfig.from_file(config, params)
    domain = default_domain_id()
    meter = StallMeter(work / 'host_probes')
    observer = Recorder(domain_id=domain)
    rig = EmulatedRig(EmulatedRigSetup(via=via, params=params, controller=control == 'topic'),
                      work / 'rig', domain).start()
    c = Campaign(rig, observer, cfg.dt, cfg.values['driver.watchdog_timeout'])
    error = ''
    try:
        for k in range(trials):
            for kill in (kill_driver, kill_rig):
                trial = attempt(c, kill)
                c.trials.append(trial)
                print(f'{k + 1}/{trials} {trial.target}: {_ms(trial.figure_s)} ms (bound '
                      f'{_ms(trial.bound_s)} ms){"" if trial.watchdog_trip_s is None else f", board watchdog {_ms(trial.watchdog_trip_s)} ms"}; {trial.note}',  # noqa: E501
                      file=sys.stderr, flush=True)
    except RuntimeError as err:
        error = str(err)
    finally:
        codes = rig.close()
        observer.close()
        for trial in c.trials:
            end = trial.killed_at + max(trial.figure_s or 0.0, trial.bound_s)
            trial.stalled_s = meter.within(trial.killed_at, end)
        for rearm in c.rearms + c.setup_failures:
            rearm['host_stalled_ms'] = _ms(meter.within(*rearm['window']))
        meter.close()
    return report(c, via, control, cfg, error, codes)


def report(c: Campaign, via: str, control: str, cfg: Any, error: str,
           codes: dict[str, int]) -> dict[str, Any]:
    """Rows and the summary per target."""
    summary = {}
    for target in ('driver_node', 'rig_process'):
        rows = [t for t in c.trials if t.target == target]
        figures = sorted(t.figure_s for t in rows if t.figure_s is not None)
        summary[target] = {
            'trials': len(rows), 'held': sum(t.held for t in rows),
            'max_ms': _ms(figures[-1]) if figures else None,
            'median_ms': _ms(figures[len(figures) // 2]) if figures else None,
            'bound_ms': _ms(rows[0].bound_s) if rows else None,
            'orphans': sum(t.orphan for t in rows),
            'board_watchdog_trips': sum(t.watchdog_trip_s is not None for t in rows)}
    return {'via': via, 'control': control, 'sample_rate_hz': cfg.values[
        'timing.sample_rate_hz'], 'watchdog_timeout_s': c.watchdog_s, 'error': error,
        'summary': summary, 'rearms': c.rearms, 'driver_restarts': c.starts,
        'exit_codes': codes, 'trials': [t.row() for t in c.trials], 'checks': c.checks,
        'setup_failures': c.setup_failures,
        'ok': not error and all(t.held for t in c.trials) and bool(c.trials)}


def table(rep: dict[str, Any]) -> str:
    """The summary as the page shows it."""
    lines = [f"via {rep['via']}, control {rep['control']}, {rep['sample_rate_hz']:g} Hz, "
             f"watchdog {rep['watchdog_timeout_s'] * 1e3:g} ms",
             f"{'SIGKILL of':14s} {'trials':>6s} {'held':>5s} {'median ms':>10s} "
             f"{'max ms':>8s} {'bound ms':>9s} {'orphans':>8s} {'board wd':>9s}"]
    for target, s in rep['summary'].items():
        lines.append(f"{target:14s} {s['trials']:6d} {s['held']:5d} {s['median_ms']!s:>10s} "
                     f"{s['max_ms']!s:>8s} {s['bound_ms']!s:>9s} {s['orphans']:8d} "
                     f"{s['board_watchdog_trips']:9d}")
    lines.append('driver_node: kill to the first zero at the device; rig_process: kill to '
                 "driver_node's report of the fault (its own clock); board wd: the board's "
                 'watchdog trips seen after the kill')
    lines.append(f"re-arms after a timing fault: {len(rep['rearms'])}" + ''.join(
        f"\n  {r['when']}: {r['reason'][:70]} (host stalled {r['host_stalled_ms']} ms)"
        for r in rep['rearms']))
    lines.append(f"starts that did not balance (started again): {len(rep['setup_failures'])}"
                 + ''.join(f"\n  {r['reason'][:90]} (host stalled {r['host_stalled_ms']} ms)"
                           for r in rep['setup_failures']))
    if rep['error']:
        lines.append(f"stopped early: {rep['error'][:300]}")
    lines.append('ok' if rep['ok'] else 'NOT ok')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    from rotpend_ros.results import add_arguments, finish
    parser = argparse.ArgumentParser(prog=NAME, description=__doc__.split('\n')[0])
    parser.add_argument('--trials', type=int, default=20, help='kills of each process')
    parser.add_argument('--via', default='serial', choices=('serial', 'can'))
    parser.add_argument('--control', default='in_loop', choices=('topic', 'in_loop'),
                        help='who balances: controller_node over DDS, or the rig process')
    parser.add_argument('--work', type=Path, help='logs (default: a temporary directory)')
    add_arguments(parser, NAME)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='kill-') as tmp:
        rep = run(args.trials, args.via, args.control, args.work or Path(tmp))
    rep['load_average'] = [round(v, 2) for v in os.getloadavg()]
    finish(args.out, args.results, NAME, TITLE, argv, rep, table(rep))
    return 0 if rep['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
