"""The fault campaign: ``python -m rotpend_ros.campaigns.faults [--per-kind N]
[--seed S] [--via serial|can] [--json FILE]`` (``make faults``).

Starts device_emulator + driver_node + controller_node (tools/hil.py), arms the driver, and
injects every fault kind of core/studies/faults.py at seeded random instants: the emulator's
faults through its stdin control lines, the process faults as signals (controller SIGKILL and
SIGSTOP, driver SIGTERM). After each injection it waits for the kind's outcome on the wire,
ends the injection (restarting a killed process), recovers as an operator does (a hand settles
the rig, calibrate when the driver needs it, clear_fault, enable) and, unless ``--quick``,
waits for the swing-up to balance again before the next one. Every time is taken from the
emulator's log of the Commands it received (core/device/wire_log.py, WireLog): the instant the
fault was applied in the emulator (or the signal sent), to the first zero Command that arrived.

Prints the table per kind; exit code 1 on any violation or a missed zero, 0 otherwise.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.device.wire_log import CommandRecord, parse_wire_lines
from rotpend_ros.core.studies.faults import (
    evaluate, expected_bounds, format_table, Injection, InjectionOutcome, kind, KIND_NAMES,
    KindRow, schedule, ScheduleParams, summarise)
from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup
from rotpend_ros.testing.processes import default_domain_id, SOURCE_ROOT, wait_for

#: the emulator's control line that starts / ends each emulator-side kind
EMULATOR_LINES: dict[str, tuple[str, str | None]] = {
    'frozen_encoder': ('freeze 1', 'unfreeze'),
    'frozen_arm': ('freeze 0', 'unfreeze'),
    'muted_device': ('mute', 'unmute'),
    'corrupted_frames': ('corrupt {rate}', 'corrupt 0'),
    'bus_errors': ('noise {rate}', 'noise 0'),
    'disconnect': ('disconnect {hold}', None),  # reopens on its own after the hold
    'amp_fault': ('amp_fault 1', 'amp_fault 0'),
    'over_current': ('over_current 1', 'over_current 0'),
}
#: how long a must-fault kind may take to show its disarm on the wire, s
DISARM_TIMEOUT_S = {'frozen_encoder': 20.0, 'frozen_arm': 20.0}
HAND_HOLD_S = 60.0  # a hand holds the rig still for a calibration (lifted after it)
ARM_RECALIBRATE_RAD = 5.0  # an arm this far out is recalibrated (zero where it stands)
#: after the driver's enable with the controller idle: the device must see no drive this long, s
IDLE_HOLD_S = 0.3


class WireTail:
    """The emulator's wire log read incrementally (the campaign polls it often)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0
        self.partial = ''
        self.commands: list[CommandRecord] = []
        self.events: list[tuple[float, str, str]] = []

    def update(self) -> WireTail:
        """Read what was appended since the last call."""
        if not self.path.exists():
            return self
        with open(self.path, encoding='utf-8') as stream:
            stream.seek(self.offset)
            text = stream.read()
            self.offset = stream.tell()
        lines = (self.partial + text).split('\n')
        self.partial = lines.pop()
        commands, events = parse_wire_lines(lines)
        self.commands += commands
        self.events += events
        return self

    def forget_before(self, t: float) -> None:
        """Drop Commands older than ``t`` (a long campaign keeps only its current window)."""
        self.commands = [c for c in self.commands if c.t >= t]

    def event_after(self, name: str, t: float) -> float | None:
        """Time of the first event ``name`` after ``t`` (None if none yet)."""
        self.update()
        return next((e for e, n, _ in self.events if n == name and e >= t), None)

    def command_after(self, t: float, test: Callable[[CommandRecord], bool]) -> float | None:
        """Arrival time of the first Command after ``t`` passing ``test``."""
        self.update()
        return next((c.t for c in self.commands if c.t >= t and test(c)), None)


@dataclasses.dataclass
class CampaignSettings:
    """How the campaign runs.

    Attributes
    ----------
    balance : bool
        Wait for a balance held ``hold_s`` before each injection (False: inject as soon as
        the rig drives, swinging up or balancing).
    hold_s : float
        Balance to hold before an injection, s.
    balance_timeout_s : float
        Longest wait for it, s (then the injection goes ahead; counted).
    """

    balance: bool = True
    hold_s: float = 1.0
    balance_timeout_s: float = 40.0


class Campaign:
    """Runs the injections on a started rig, observed by a Recorder."""

    def __init__(self, rig: EmulatedRig, observer: Any, settings: CampaignSettings,
                 say: Callable[[str], None] = print) -> None:
        self.rig = rig
        self.obs = observer
        self.settings = settings
        self.say = say
        self.tail = WireTail(rig.wire_log)
        self.balance_timeouts = 0
        self.rearms = 0
        self.hand_on = False
        self.idle_checks: list[tuple[str, bool]] = []

    # --- operator steps ------------------------------------------------------------------
    def _emulator(self, line: str) -> float:
        """Send a control line; the instant the emulator applied it (its log)."""
        sent = time.monotonic()
        self.rig.children['emulator'].send(line)
        name = line.split()[0]
        applied = wait_for(lambda: self.tail.event_after(name, sent), 5.0)
        if applied is None:
            raise RuntimeError(f'the emulator did not apply {line!r}')
        return applied

    def _arm_position(self) -> float:
        with self.obs.lock:
            return abs(self.obs.data.position[-1][0]) if self.obs.data.position else 0.0

    def _calibrate(self) -> None:
        from std_srvs.srv import Trigger
        self._hand()
        self.obs.call(Trigger, 'driver_node/calibrate', Trigger.Request())

    def _hand(self, on: bool = True) -> None:
        """A hand holds the rig still (until lifted: the swing-up must not fight it)."""
        if on or self.hand_on:
            self._emulator(f'settle {HAND_HOLD_S if on else 0.0}')
        self.hand_on = on

    def arm(self, timeout_s: float = 30.0) -> float:
        """Clear, calibrate where needed, enable the driver, then the controller; returns the
        instant the successful enable request was sent.

        The controller left idle by a fault stays so through clear_fault and the driver's
        enable: the device must see no drive until the controller's own enable
        (:attr:`idle_checks` holds the controller's mode at the re-arm and whether the device
        saw a non-zero set-point in IDLE_HOLD_S after the driver's enable).
        """
        deadline = time.monotonic() + timeout_s
        calibrated_at = -1.0
        # a controller that was stopped catches up on the hardware's state first
        wait_for(lambda: self.obs.mode in ('fault', 'idle'), 2.0)
        mode_at_arm = self.obs.mode
        while time.monotonic() < deadline:
            answer = self.obs.clear_fault()
            if not answer.success:  # the link is still down
                time.sleep(0.1)  # retry pacing
                continue
            far = self._arm_position() > ARM_RECALIBRATE_RAD
            if far and time.monotonic() - calibrated_at > 3.0:
                self._calibrate()
                calibrated_at = time.monotonic()
            t_enable = time.monotonic()
            answer = self.obs.enable_driver(True)
            if answer.success:
                self._hand(False)
                if self.obs.mode in ('fault', 'idle'):
                    time.sleep(IDLE_HOLD_S)  # the window the device must see no drive in
                    moved = self.tail.command_after(
                        t_enable, lambda c: c.enable and c.setpoint != 0) is not None
                    self.idle_checks.append((mode_at_arm, moved))
                    self.obs.enable_controller(True)
                return t_enable
            if 'call calibrate' in answer.message and time.monotonic() - calibrated_at > 3.0:
                self._calibrate()
                calibrated_at = time.monotonic()
            time.sleep(0.1)  # retry pacing: calibrating needs its rest window first
        raise TimeoutError(f'could not arm the driver within {timeout_s} s: '
                           f'{self.obs.driver_diag().get("fault_reason")}')

    def prepare(self, attempts: int = 30) -> None:
        """Arm (unless it drives on from the last injection) and wait until the rig drives,
        and balances; a fault on the way (a stall of this shared machine) re-arms, after a
        pause (stalls come in bursts)."""
        for attempt in range(attempts):
            if attempt:
                time.sleep(0.5)  # retry pacing
            now = time.monotonic()
            last = self.tail.update().commands[-1:]
            if last and last[0].enable and last[0].t > now - 0.1:
                t_enable = now  # armed already: a clear_fault would disarm it
            else:
                t_enable = self.arm()
            t_drive = wait_for(lambda: self.tail.command_after(
                t_enable, lambda c: c.enable and c.setpoint != 0), 10.0)
            if t_drive is None:
                self.rearms += 1
                continue

            def faulted() -> bool:
                return self.tail.command_after(t_drive, lambda c: not c.enable) is not None

            if self.settings.balance:
                def balanced() -> bool:
                    since = self.obs.balanced_since(2.0)
                    return since is not None and time.monotonic() - since >= \
                        self.settings.hold_s
                done = wait_for(lambda: faulted() or balanced(),
                                self.settings.balance_timeout_s, 0.05)
                self.balance_timeouts += not done
            if not faulted():
                return
            self.rearms += 1
            if attempt % 5 == 4 and not any(t > time.monotonic() - 1.0
                                            for t in self.obs.data.command_rx[-5:]):
                # Five re-arms and the controller is not heard at all: start a new one (a
                # controller left unheard over DDS, seen once in CI), as after a SIGKILL.
                self.say('  the controller is not heard: restarting it')
                self.rig.children['controller'].stop()
                self._restart_controller()
        raise TimeoutError(f'the rig did not drive without a fault in {attempts} attempts: '
                           f'{self.obs.driver_diag().get("fault_reason")}')

    # --- one injection -----------------------------------------------------------------
    def inject(self, inj: Injection) -> float:
        """Apply the fault; the instant it was applied."""
        children = self.rig.children
        if inj.kind in EMULATOR_LINES:
            line = EMULATOR_LINES[inj.kind][0].format(rate=inj.rate, hold=inj.hold_s)
            return self._emulator(line)
        sig, who = {'controller_sigkill': (signal.SIGKILL, 'controller'),
                    'controller_sigstop': (signal.SIGSTOP, 'controller'),
                    'driver_sigterm': (signal.SIGTERM, 'driver')}[inj.kind]
        t = time.monotonic()
        children[who].popen.send_signal(sig)
        return t

    def end(self, inj: Injection, t_inject: float, detail: dict[str, Any]) -> bool:
        """End the injection (restart what it killed); True if the driver stayed up."""
        children = self.rig.children
        if inj.kind in EMULATOR_LINES:
            end_line = EMULATOR_LINES[inj.kind][1]
            if end_line is None:  # the disconnect: wait for the port to reopen
                if wait_for(lambda: self.tail.event_after('open', t_inject), 10.0) is None:
                    raise RuntimeError('the emulator did not reopen its port')
            else:
                self._emulator(end_line)
        elif inj.kind == 'controller_sigkill':
            children['controller'].stop()
            detail['controller_starts'] = self._restart_controller()
        elif inj.kind == 'controller_sigstop':
            children['controller'].popen.send_signal(signal.SIGCONT)
        up = children['driver'].running
        if inj.kind == 'driver_sigterm':
            detail['driver_exit'] = children['driver'].stop(signal.SIGTERM, timeout=10.0)
            self._hand()  # the new driver calibrates at configure: the rig at rest
            t_restart = time.monotonic()
            self.rig.start_driver()
            ready = wait_for(lambda: self.tail.command_after(t_restart, lambda c: True)
                             and self.obs.driver_diag().get('state') in ('disarmed', 'fault'),
                             60.0)
            if ready is None:
                raise RuntimeError('the restarted driver did not come up')
        return up

    def _restart_controller(self, attempts: int = 4, timeout_s: float = 20.0) -> int:
        """Start a new controller until its commands reach the observer; returns the starts
        it took. (A replacement of a SIGKILLed controller was seen here to stay unheard over
        DDS for more than 60 s once in 20 restarts; a second start was heard.)"""
        for n in range(1, attempts + 1):
            t_restart = time.monotonic()
            self.rig.start_controller()
            if wait_for(lambda: any(t > t_restart for t in self.obs.data.command_rx[-5:]),
                        timeout_s) is not None:
                return n
            self.say(f'  the restarted controller is not heard after {timeout_s} s: again')
            self.rig.children['controller'].stop()
        raise RuntimeError(f'no restarted controller was heard in {attempts} starts')

    def run_one(self, inj: Injection) -> InjectionOutcome:
        """Prepare, inject, wait for the outcome, end, evaluate."""
        self.prepare()
        self.tail.forget_before(time.monotonic() - 1.0)
        diag0 = int(self.obs.driver_diag().get('link_decode_errors', '0'))
        time.sleep(inj.delay_s)  # the seeded instant of the injection (not a synchronisation)
        t_inject = self.inject(inj)
        k = kind(inj.kind)
        if k.must_fault:
            disarm = wait_for(lambda: self.tail.command_after(t_inject, lambda c: not c.enable),
                              DISARM_TIMEOUT_S.get(inj.kind, 5.0))
            if disarm is None:
                self.say(f'  {inj.kind}: no disarm on the wire')
            else:  # the zero output established: a few disarmed Commands on the wire
                wait_for(lambda: sum(1 for c in self.tail.update().commands
                                     if c.t >= disarm) >= 5, 2.0)
        # the injection stays on for its hold (a disconnect lasts it by itself)
        wait_for(lambda: time.monotonic() >= t_inject + inj.hold_s, inj.hold_s + 1.0)
        detail: dict[str, Any] = {'rate': inj.rate, 'hold_s': inj.hold_s,
                                  'delay_s': inj.delay_s}
        up = self.end(inj, t_inject, detail)
        if not k.must_fault:
            decode = wait_for(lambda: int(self.obs.driver_diag().get(
                'link_decode_errors', '0')) - diag0, 3.0)
            detail['decode_errors'] = decode or 0
        # The window ends at the fresh enable after clear_fault, or, when the rig drove on
        # through the fault (no disarm on the wire), now.
        disarmed = self.tail.command_after(t_inject, lambda c: not c.enable) is not None
        checks = len(self.idle_checks)
        t_enable = self.arm() if disarmed else None
        for mode, moved in self.idle_checks[checks:]:
            detail['controller_mode_at_rearm'] = mode
            detail['moved_before_controller_enable'] = moved
        t_end = time.monotonic() if t_enable is None else t_enable
        self.tail.update()
        trips = [t for t, n, _ in self.tail.events if n == 'watchdog_trip']
        out = evaluate(self.tail.commands, inj.kind, t_inject, t_end, t_enable,
                       device_zeros=trips)
        out.driver_up = up
        out.detail = detail
        return out

    def run(self, injections: list[Injection]) -> list[InjectionOutcome]:
        """Every injection in order; prints one line each."""
        outcomes = []
        for inj in injections:
            out = self.run_one(inj)
            outcomes.append(out)
            zero = '-' if out.zero_s is None else f'{out.zero_s * 1e3:.1f} ms'
            self.say(f'[{inj.index + 1}/{len(injections)}] {inj.kind:<20} zero {zero:>10}  '
                     f'violations {out.violations}  driver up {out.driver_up}')
        return outcomes


def run_campaign(args: argparse.Namespace, say: Callable[[str], None] = print
                 ) -> dict[str, Any]:
    """Start the rig, run the campaign, return the report (rows and injections)."""
    from rotpend_ros.testing.observer import Recorder  # rclpy only where a run needs it
    kinds = [k.strip() for k in args.kinds.split(',')] if args.kinds else list(KIND_NAMES)
    # --quick injects sooner after arming: the criterion needs a driving rig, not a balance
    ranges = ScheduleParams(delay_s=(0.1, 0.6)) if args.quick else ScheduleParams()
    injections = schedule(kinds, args.per_kind, args.seed, ranges)
    cfg = RigConfig.from_file(args.config)
    bounds = expected_bounds(cfg.values['driver.watchdog_timeout'],
                             cfg.values['driver.stale_timeout'],
                             cfg.values['emulator.watchdog_timeout'], cfg.dt,
                             device_wait_s=2 * cfg.dt)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = default_domain_id()
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='faults-'))
    setup = EmulatedRigSetup(via=args.via, config=args.config,
                             params={'controller.executor': 'single_threaded'})
    observer = Recorder(domain_id=domain)
    started = time.monotonic()
    try:
        with EmulatedRig(setup, work, domain) as rig:
            ready = wait_for(lambda: observer.driver_diag().get('state') in
                             ('disarmed', 'fault') and observer.mode, 60.0)
            if not ready:
                raise RuntimeError(f'the rig did not come up (logs in {work})')
            campaign = Campaign(rig, observer, CampaignSettings(balance=not args.quick),
                                say)
            outcomes = campaign.run(injections)
            codes = rig.close()
    finally:
        observer.close()
    rows = summarise(outcomes, bounds)
    return {'via': args.via, 'per_kind': args.per_kind, 'seed': args.seed,
            'balance': not args.quick, 'balance_timeouts': campaign.balance_timeouts,
            'rearms': campaign.rearms,
            'wall_s': round(time.monotonic() - started, 1), 'exit_codes': codes,
            'work_dir': str(work), 'rows': [dataclasses.asdict(r) for r in rows],
            'injections': [dataclasses.asdict(o) for o in outcomes]}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='faults', description=__doc__.split('\n')[0])
    parser.add_argument('--per-kind', type=int, default=20, help='injections of each kind')
    parser.add_argument('--seed', type=int, default=0, help='seed of the schedule')
    parser.add_argument('--via', choices=('serial', 'can'), default='serial')
    parser.add_argument('--json', help='write the report (rows and injections) here')
    parser.add_argument('--kinds', help=f'comma-separated subset (default: all of '
                        f'{", ".join(KIND_NAMES)}; frozen_arm only by name)')
    parser.add_argument('--quick', action='store_true',
                        help='inject as soon as the rig drives (no balance wait)')
    parser.add_argument('--config', default=str(SOURCE_ROOT / 'config' / 'furuta.yaml'))
    parser.add_argument('--work-dir', help='logs and the wire log (default: a temp dir)')
    args = parser.parse_args(argv)
    if args.per_kind < 1:
        parser.error(f'--per-kind must be at least 1, got {args.per_kind}')
    if args.kinds:
        for name in args.kinds.split(','):
            try:
                kind(name.strip())
            except ValueError as err:
                parser.error(str(err))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return report_exit(run_campaign(args), args)


def report_exit(report: dict[str, Any], args: argparse.Namespace) -> int:
    """Print the table, write the JSON, return the exit code."""
    rows = [KindRow(**r) for r in report['rows']]
    print(format_table(rows))
    print(f'{report["via"]}, {report["per_kind"]} per kind, seed {report["seed"]}, '
          f'balance wait {"on" if report["balance"] else "off"} '
          f'({report["balance_timeouts"]} timeouts), {report["rearms"]} re-arms after a fault '
          f'on the way, wall {report["wall_s"]} s')
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    exits = [o['detail']['driver_exit'] for o in report['injections']
             if 'driver_exit' in o['detail']]
    if exits:
        print(f'driver exit codes on SIGTERM: {exits}')
    bad = sum(r.violations + r.missed for r in rows)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
