"""The fault campaign's pure part: the seeded schedule of injections, the evaluation of the
device-side command log around each one, and the table per fault kind.

Every figure comes from the device's own log (core/device/wire_log.py, WireLog): the Commands
it received with their host monotonic arrival times, and the instant a fault was applied in the
emulator (its event line) or the signal was sent to a process. Nothing here asks the driver.

Per injection (:func:`evaluate`), over the window from the injection to the campaign's fresh
enable request (or the window's end when it did not re-enable):

* **disarm**: the first Command with ENABLE=0 (the driver's fault, or its shutdown);
* **zero**: the start of the last run of zero set-points that lasts to the window's end (the
  output went to zero and stayed there), or the device's own watchdog trip before it when no
  driving Command reached the device in between (a closed port: the host cannot reach it);
  the time to zero is measured from the injection;
* **violation**: a Command with ENABLE=1 and a non-zero set-point after the disarm, before the
  fresh enable that followed a clear_fault (the motor moved without being armed again).

A kind that must fault and shows no zero in its window is *missed*. Kinds that may be survived
(corrupted frames at a low rate, bus noise) count as survived when no disarm happened: then
every non-zero set-point of the window came with ENABLE from an armed driver.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Sequence

from rotpend_ros.core.device.wire_log import CommandRecord


@dataclass(frozen=True)
class FaultKind:
    """One kind of injected fault.

    Attributes
    ----------
    name : str
        Key of the kind (table row, ``--kinds``).
    must_fault : bool
        True: the output must go to zero (no zero is a miss). False: it may be survived.
    description : str
        What is injected, for the README and the table's legend.
    """

    name: str
    must_fault: bool
    description: str


#: every fault kind the campaign injects, in table order
KINDS: tuple[FaultKind, ...] = (
    FaultKind('frozen_encoder', True, 'the pendulum counter stops changing (broken encoder)'),
    FaultKind('muted_device', True, 'the device sends no Feedback (commands still received)'),
    FaultKind('corrupted_frames', False, 'a seeded 5-50 % of the Feedbacks sent corrupted'),
    FaultKind('bus_errors', False, 'line noise: garbage bytes (serial) or bad frames (CAN)'),
    FaultKind('disconnect', True, 'the device closes its port and reopens it later'),
    FaultKind('amp_fault', True, 'the amplifier reports AMP_FAULT and drives no current'),
    FaultKind('over_current', True, 'the current sensor reads beyond the limit while driving'),
    FaultKind('controller_sigkill', True, 'controller_node killed (restarted after)'),
    FaultKind('controller_sigstop', True, 'controller_node stopped (a hung controller), '
                                          'then continued'),
    FaultKind('driver_sigterm', True, 'driver_node terminated (restarted after)'),
)
KIND_NAMES = tuple(k.name for k in KINDS)
#: kinds that are only asked for by name (a known gap the default campaign reports separately)
EXTRA_KINDS: tuple[FaultKind, ...] = (
    FaultKind('frozen_arm', True, 'the arm counter stops changing'),
)


def kind(name: str) -> FaultKind:
    """The kind called ``name`` (ValueError naming the known kinds otherwise)."""
    for k in KINDS + EXTRA_KINDS:
        if k.name == name:
            return k
    known = ', '.join(k.name for k in KINDS + EXTRA_KINDS)
    raise ValueError(f'unknown fault kind {name!r}; known: {known}')


@dataclass(frozen=True)
class Injection:
    """One planned injection.

    Attributes
    ----------
    kind : str
        Fault kind name.
    index : int
        Position in the campaign (0 first).
    delay_s : float
        Time the rig drives (or balances) before the injection, s.
    hold_s : float
        How long the injection stays on before the campaign ends it, s (kinds that end on
        their own, such as a disconnect, use it as their duration).
    rate : float
        Corruption or noise probability per frame (0 for other kinds).
    """

    kind: str
    index: int
    delay_s: float
    hold_s: float
    rate: float = 0.0


@dataclass(frozen=True)
class ScheduleParams:
    """Ranges the seeded schedule draws from (uniform).

    Attributes
    ----------
    delay_s : tuple of float
        Driving time before each injection, s.
    hold_s : tuple of float
        Injection duration, s.
    rate : tuple of float
        Corrupted-frame and noise rates (5-50 %).
    """

    delay_s: tuple[float, float] = (0.2, 1.5)
    hold_s: tuple[float, float] = (0.2, 0.6)
    rate: tuple[float, float] = (0.05, 0.5)


def schedule(kinds: Sequence[str], per_kind: int, seed: int,
             params: ScheduleParams = ScheduleParams()) -> list[Injection]:
    """``per_kind`` injections of every kind in a seeded random order with seeded instants.

    Parameters
    ----------
    kinds : sequence of str
        Fault kind names (each checked).
    per_kind : int
        Injections per kind (>= 1).
    seed : int
        Seed of the order, delays, durations and rates: the same seed plans the same campaign.
    params : ScheduleParams
        Ranges drawn from.

    Returns
    -------
    list of Injection
        In campaign order.
    """
    if per_kind < 1:
        raise ValueError(f'per_kind must be at least 1, got {per_kind}')
    names = [kind(k).name for k in kinds]
    if not names:
        raise ValueError('no fault kinds to inject')
    rng = random.Random(seed)
    order = [k for k in names for _ in range(per_kind)]
    rng.shuffle(order)
    out = []
    for i, name in enumerate(order):
        rate = rng.uniform(*params.rate) if name in ('corrupted_frames', 'bus_errors') else 0.0
        out.append(Injection(name, i, round(rng.uniform(*params.delay_s), 3),
                             round(rng.uniform(*params.hold_s), 3), round(rate, 3)))
    return out


@dataclass
class InjectionOutcome:
    """What the device's log shows around one injection.

    Attributes
    ----------
    kind : str
        Fault kind name.
    t_inject : float
        Instant the fault was applied (host monotonic, s).
    zero_s : float or None
        Time from the injection to the first Command of the final zero run, s (None: the
        output did not go to zero and stay there).
    disarm_s : float or None
        Time from the injection to the first Command with ENABLE=0, s.
    violations : int
        Commands with ENABLE and a non-zero set-point after the disarm and before the fresh
        enable.
    commands : int
        Commands the device received in the window.
    driver_up : bool
        The driver process was still running when the injection ended.
    detail : dict
        Free-form notes of the run (the rate, the driver's exit code, recoveries).
    """

    kind: str
    t_inject: float
    zero_s: float | None
    disarm_s: float | None
    violations: int
    commands: int
    driver_up: bool = True
    detail: dict[str, object] = field(default_factory=dict)

    @property
    def survived(self) -> bool:
        """No disarm in the window: the rig drove on through the fault."""
        return self.disarm_s is None


def evaluate(commands: Sequence[CommandRecord], kind_name: str, t_inject: float,
             t_end: float, t_enable: float | None = None,
             device_zeros: Sequence[float] = (), min_run: int = 3) -> InjectionOutcome:
    """Evaluate the device's Commands around one injection.

    Parameters
    ----------
    commands : sequence of CommandRecord
        The device's log (arrival times, host monotonic s), any order.
    kind_name : str
        Fault kind name.
    t_inject : float
        Instant the fault was applied, s.
    t_end : float
        End of the window, s: the instant the campaign sent its fresh enable request after
        clear_fault (driving after it is legitimate), or the next injection.
    t_enable : float or None
        Instant of that enable request, s, if one was sent (it then bounds the window).
    device_zeros : sequence of float
        Instants the device zeroed its output on its own (its watchdog trips), s: while its
        port is closed no host Command can reach it, and its watchdog is the zero.
    min_run : int
        Fewest zero Commands the final run must hold to count as the output gone to zero (a
        balancing controller may command an exact zero once).

    Returns
    -------
    InjectionOutcome
        Times to zero and to disarm, violations.
    """
    if not math.isfinite(t_inject) or not math.isfinite(t_end) or t_end < t_inject:
        raise ValueError(f'window [{t_inject}, {t_end}] is not a finite interval')
    end = t_end if t_enable is None else min(t_end, t_enable)
    window = sorted((c for c in commands if t_inject <= c.t < end), key=lambda c: c.t)
    disarm = next((c.t for c in window if not c.enable), None)
    zero, run = None, 0
    for c in reversed(window):
        if c.setpoint != 0:
            break
        zero, run = c.t, run + 1
    if zero is not None and run < min_run:
        zero = None
    if zero is not None:
        # The device's own zero counts if no driving Command reached it after it.
        driven = [c.t for c in window if c.setpoint != 0 and c.enable]
        for t in sorted(d for d in device_zeros if t_inject <= d < zero):
            if not any(t < d < zero for d in driven):
                zero = t
                break
    violations = 0 if disarm is None else sum(
        1 for c in window if c.t > disarm and c.enable and c.setpoint != 0)
    return InjectionOutcome(kind_name, t_inject, None if zero is None else zero - t_inject,
                            None if disarm is None else disarm - t_inject, violations,
                            len(window))


@dataclass
class KindRow:
    """One row of the table: the injections of a kind together.

    Attributes
    ----------
    kind : str
        Fault kind name.
    count : int
        Injections.
    zeroed : int
        Injections whose output went to zero and stayed there.
    missed : int
        Injections of a must-fault kind without a zero.
    survived : int
        Injections driven through without a disarm.
    worst_zero_ms : float or None
        Largest time to zero, ms.
    median_zero_ms : float or None
        Median time to zero, ms.
    bound_ms : float or None
        The kind's expected bound on the time to zero, ms (None: none claimed).
    late : int
        Zeros later than the bound.
    violations : int
        Driving Commands without a fresh enable, summed.
    driver_up : int
        Injections after which the driver process was still running.
    """

    kind: str
    count: int
    zeroed: int
    missed: int
    survived: int
    worst_zero_ms: float | None
    median_zero_ms: float | None
    bound_ms: float | None
    late: int
    violations: int
    driver_up: int


def summarise(outcomes: Sequence[InjectionOutcome], bounds_s: dict[str, float] | None = None
              ) -> list[KindRow]:
    """The table: one row per kind, in :data:`KINDS` order (extra kinds last).

    Parameters
    ----------
    outcomes : sequence of InjectionOutcome
        Every evaluated injection.
    bounds_s : dict, optional
        Expected bound on the time to zero per kind, s.
    """
    bounds_s = bounds_s or {}
    order = [k.name for k in KINDS + EXTRA_KINDS]
    rows = []
    for name in order:
        mine = [o for o in outcomes if o.kind == name]
        if not mine:
            continue
        must = kind(name).must_fault
        zeros = sorted(o.zero_s for o in mine if o.zero_s is not None)
        bound = bounds_s.get(name)
        rows.append(KindRow(
            name, len(mine), len(zeros), sum(1 for o in mine if must and o.zero_s is None),
            sum(1 for o in mine if o.survived),
            round(zeros[-1] * 1e3, 2) if zeros else None,
            round(zeros[len(zeros) // 2] * 1e3, 2) if zeros else None,
            None if bound is None else round(bound * 1e3, 1),
            0 if bound is None else sum(1 for z in zeros if z > bound),
            sum(o.violations for o in mine), sum(1 for o in mine if o.driver_up)))
    return rows


def expected_bounds(watchdog_s: float, stale_s: float, device_watchdog_s: float, dt: float,
                    slack_samples: int = 3, device_wait_s: float = 0.0) -> dict[str, float]:
    """Bounds on the time to zero each kind promises, s: the timeout that answers it plus
    ``slack_samples`` samples (the I/O thread's grid and a late wake-up).

    Parameters
    ----------
    watchdog_s : float
        driver.watchdog_timeout, s (a silent controller).
    stale_s : float
        driver.stale_timeout, s (no device frame).
    device_watchdog_s : float
        emulator.watchdog_timeout, s: a closed port (disconnect) is answered by the
        device's own watchdog, since no host Command reaches it.
    dt : float
        Sample period, s.
    slack_samples : int
        Samples of slack.
    device_wait_s : float
        Extra allowance for a status the device reports in its next Feedback, s.
    """
    slack = slack_samples * dt
    return {'muted_device': stale_s + slack, 'disconnect': device_watchdog_s + slack,
            'amp_fault': slack + device_wait_s, 'over_current': slack + device_wait_s,
            'controller_sigkill': watchdog_s + slack, 'controller_sigstop': watchdog_s + slack,
            'driver_sigterm': slack}


def format_table(rows: Sequence[KindRow]) -> str:
    """The table as fixed-width text (one line per kind and a header)."""
    def ms(v: float | None) -> str:
        return '-' if v is None else f'{v:.1f}'
    head = (f'{"kind":<20}{"count":>6}{"zeroed":>7}{"missed":>7}{"survived":>9}'
            f'{"worst ms":>10}{"median ms":>10}{"bound ms":>9}{"late":>5}'
            f'{"violations":>11}{"driver up":>10}')
    lines = [head, '-' * len(head)]
    for r in rows:
        lines.append(f'{r.kind:<20}{r.count:>6}{r.zeroed:>7}{r.missed:>7}{r.survived:>9}'
                     f'{ms(r.worst_zero_ms):>10}{ms(r.median_zero_ms):>10}{ms(r.bound_ms):>9}'
                     f'{r.late:>5}{r.violations:>11}{f"{r.driver_up}/{r.count}":>10}')
    return '\n'.join(lines)
