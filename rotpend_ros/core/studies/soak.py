"""The soak's pure part: the seeded disturbances, the device-side wire
figures per minute, balance held between disturbances and the recoveries, resource growth.

Times are host monotonic seconds; the wire figures come from the emulator's log of the
Commands it received (core/device/wire_log.py, WireLog), the balance from the joint_states a
recorder saw.
"""
from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rotpend_ros.core.device.wire_log import CommandRecord
from rotpend_ros.core.stats import percentile_ms


@dataclass(frozen=True)
class SoakDisturbance:
    """One planned disturbance.

    Attributes
    ----------
    t : float
        Time after the soak began, s.
    kind : str
        'impulse' (a tap on the pendulum) or 'restart' (disable, then enable: a swing-up).
    value : float
        Impulse in N m s (signed); 0 for a restart.
    """

    t: float
    kind: str
    value: float = 0.0


def disturbances(duration_s: float, seed: int, period_s: tuple[float, float] = (10.0, 20.0),
                 impulse_nms: tuple[float, float] = (0.003, 0.008),
                 restart_every_s: float = 180.0, quiet_after_restart_s: float = 10.0
                 ) -> list[SoakDisturbance]:
    """Seeded impulses every ``period_s`` and a restart every ``restart_every_s``.

    Parameters
    ----------
    duration_s : float
        Soak length, s.
    seed : int
        Seed of the instants, magnitudes and signs.
    period_s : tuple of float
        Range of the time between impulses, s (uniform).
    impulse_nms : tuple of float
        Range of the impulse magnitude, N m s (uniform, random sign).
    restart_every_s : float
        Time between swing-up restarts, s (inf: none).
    quiet_after_restart_s : float
        No impulse this soon after a restart (the swing-up and catch), s.

    Returns
    -------
    list of SoakDisturbance
        In time order.
    """
    if duration_s <= 0 or period_s[0] <= 0 or period_s[1] < period_s[0]:
        raise ValueError(f'need a positive duration and period range, got {duration_s} s, '
                         f'{period_s}')
    rng = random.Random(seed)
    restarts = [SoakDisturbance(k * restart_every_s, 'restart')
                for k in range(1, int(duration_s / restart_every_s) + 1)
                if k * restart_every_s < duration_s] if restart_every_s > 0 else []
    out = list(restarts)
    t = rng.uniform(*period_s)
    while t < duration_s:
        value = rng.uniform(*impulse_nms) * rng.choice((-1.0, 1.0))
        if not any(0.0 <= t - r.t < quiet_after_restart_s or 0.0 <= r.t - t < 2.0
                   for r in restarts):
            out.append(SoakDisturbance(round(t, 3), 'impulse', round(value, 5)))
        t += rng.uniform(*period_s)
    return sorted(out, key=lambda d: d.t)


def wire_minutes(commands: Sequence[CommandRecord], t0: float, t1: float, dt: float,
                 minute_s: float = 60.0) -> list[dict[str, float]]:
    """Device-side figures of the Commands per minute.

    Parameters
    ----------
    commands : sequence of CommandRecord
        The device's log, arrival times (s) in order.
    t0, t1 : float
        The soak's span, s.
    dt : float
        Sample period, s (one Command is due each sample).
    minute_s : float
        Bin length, s (a last bin shorter than half of it joins the one before).

    Returns
    -------
    list of dict
        Per bin: ``commands``; ``late`` (gaps between two driving Commands longer than 1.5
        samples); ``missed`` (samples without a Command inside those gaps); ``over_3``
        (gaps longer than 3 samples: the stress run's criterion); ``gap_max_ms``;
        ``gap_p99_ms``.
    """
    # Gaps between consecutive driving Commands only: a disarmed driver sends its ENABLE=0
    # Commands at the heartbeat period, not each sample.
    cmds = [c for c in commands if t0 <= c.t < t1]
    t = np.array([c.t for c in cmds])
    driving = np.array([c.enable for c in cmds], dtype=bool)
    out = []
    edges = np.arange(t0, t1 + 1e-9, minute_s)
    if edges[-1] < t1:
        edges = np.append(edges, t1)
    if len(edges) > 2 and edges[-1] - edges[-2] < minute_s / 2:
        edges = np.delete(edges, -2)  # a short last bin joins the minute before it
    for a, b in zip(edges[:-1], edges[1:]):
        in_bin = (t >= a) & (t < b)
        sel = t[in_bin]
        both = driving[in_bin][1:] & driving[in_bin][:-1]
        gaps = np.diff(sel)[both] if sel.size > 1 else np.zeros(0)
        late = gaps[gaps > 1.5 * dt]
        out.append({'t0_s': round(float(a - t0), 3), 'commands': int(sel.size),
                    'late': int(late.size), 'over_3': int(np.sum(gaps > 3.0 * dt)),
                    'missed': int(np.sum(np.maximum(np.round(late / dt) - 1, 0))),
                    'gap_max_ms': round(float(gaps.max()) * 1e3, 3) if gaps.size else 0.0,
                    'gap_p99_ms': round(percentile_ms(gaps, 99), 3) if gaps.size else 0.0})
    return out


@dataclass
class BalanceReport:
    """Balance between disturbances.

    Attributes
    ----------
    held_pct : float
        Share of the time from each recovery to the next disturbance with the pendulum in
        the band, %.
    recoveries : int
        Disturbances after which the pendulum was held in the band for the hold time before
        the next one.
    disturbances : int
        Disturbances evaluated.
    recovery_s : list of float or None
        Time from each disturbance to the start of its held balance, s (None: not
        recovered).
    """

    held_pct: float
    recoveries: int
    disturbances: int
    recovery_s: list[float | None]


def balance_report(t: Sequence[float], pendulum_deg: Sequence[float],
                   disturbance_t: Sequence[float], t_end: float, limit_deg: float = 2.0,
                   hold_s: float = 1.0) -> BalanceReport:
    """Recoveries and time in band after each disturbance.

    Parameters
    ----------
    t : sequence of float
        Sample times, s, increasing.
    pendulum_deg : sequence of float
        Wrapped pendulum angle from upright, degrees.
    disturbance_t : sequence of float
        Disturbance instants, s, increasing.
    t_end : float
        End of the soak, s.
    limit_deg : float
        Band, degrees.
    hold_s : float
        Time in band that counts as recovered, s.
    """
    t = np.asarray(t, dtype=float)
    inside = np.abs(np.asarray(pendulum_deg, dtype=float)) < limit_deg
    ends = list(disturbance_t[1:]) + [t_end]
    recovery: list[float | None] = []
    in_band = total = 0.0
    for start, stop in zip(disturbance_t, ends):
        sel = (t >= start) & (t < stop)
        ts, ok = t[sel], inside[sel]
        found = None
        run_start = None
        for ti, oi in zip(ts, ok):
            if not oi:
                run_start = None
                continue
            run_start = ti if run_start is None else run_start
            if ti - run_start >= hold_s:
                found = run_start
                break
        recovery.append(None if found is None else round(float(found - start), 3))
        if found is not None:
            after = ts >= found
            in_band += float(np.sum(ok[after]))
            total += float(np.sum(after))
    held = 100.0 * in_band / total if total else 0.0
    return BalanceReport(round(held, 3), sum(r is not None for r in recovery), len(recovery),
                         recovery)


def growth(start: dict[str, dict[str, int]], end: dict[str, dict[str, int]]
           ) -> dict[str, dict[str, int]]:
    """Per process, end minus start of each resource (``rss_kb``, ``fds``)."""
    return {name: {k: end[name][k] - v for k, v in values.items() if k in end[name]}
            for name, values in start.items() if name in end}


@dataclass
class GraphEvents:
    """DDS discovery events as a soak sees them: nodes that join or leave the domain.

    Fed with the ROS graph's node names at each poll (the observer's view of discovery); the
    first poll is the baseline. In a healthy soak nothing joins or leaves after it (a restart
    is a disable/enable, not a new participant), so any event is a lost or re-found peer.

    Attributes
    ----------
    joined, left : list of tuple
        (poll time, s; node name) of each node that appeared / disappeared since the baseline.
    """

    joined: list[tuple[float, str]]
    left: list[tuple[float, str]]
    _last: frozenset[str] | None = None

    @classmethod
    def empty(cls) -> 'GraphEvents':
        return cls([], [])

    def poll(self, t: float, names: Sequence[str]) -> None:
        """Record one view of the graph (``t`` in s, the fully qualified node names)."""
        now = frozenset(names)
        if self._last is not None:
            self.joined += [(t, n) for n in sorted(now - self._last)]
            self.left += [(t, n) for n in sorted(self._last - now)]
        self._last = now

    def summary(self) -> dict[str, object]:
        """Counts and the first few events, for the JSON report."""
        return {'joined': len(self.joined), 'left': len(self.left),
                'events': sorted([(round(t, 1), '+' + n) for t, n in self.joined]
                                 + [(round(t, 1), '-' + n) for t, n in self.left])[:20]}
