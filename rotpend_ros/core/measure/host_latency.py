"""Stalls of the host itself, told apart from gaps of the rig's own software.

A probe thread at the highest real-time priority sleeps to absolute deadlines every
``period_s`` and records each wake-up later than ``threshold_s`` as a :class:`Stall`: the
interval from the deadline to the wake-up, in which nothing at a lower priority on that CPU
can have run either (the cyclictest measurement). On a virtual machine whose host deschedules
its vCPUs, such stalls reach tens of milliseconds on an idle guest, and no process inside can
keep a period shorter than them. The stress run (tools/stress.py) runs one probe per CPU beside
the rig and charges each device-side gap between driving Commands to the host only by the
stalled time inside it: a gap is the software's when, with the stalled time taken out, it is
still longer than the limit.

Times are CLOCK_MONOTONIC seconds, the clock of the emulator's wire log.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np


@dataclass(frozen=True)
class Stall:
    """One late wake-up of a probe: from its deadline to the moment it ran, s."""

    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass
class ProbeResult:
    """What one probe saw: its wake-ups, the latest one (s) and its stalls."""

    cycles: int = 0
    late_max_s: float = 0.0
    stalls: list[Stall] = field(default_factory=list)


def run_probe(period_s: float, duration_s: float, threshold_s: float,
              stopped: Callable[[], bool] = lambda: False,
              clock: Callable[[], float] = time.monotonic,
              sleep: Callable[[float], None] = time.sleep) -> ProbeResult:
    """Sleep to absolute deadlines ``period_s`` apart for ``duration_s`` (or until
    ``stopped()``), recording every wake-up more than ``threshold_s`` late.

    After a late wake-up the grid restarts from it (no burst of catch-up wake-ups that would
    each count as late).
    """
    result = ProbeResult()
    deadline = clock()
    end = deadline + duration_s
    while not stopped():
        deadline += period_s
        remaining = deadline - clock()
        if remaining > 0:
            sleep(remaining)
        now = clock()
        late = now - deadline
        result.cycles += 1
        result.late_max_s = max(result.late_max_s, late)
        if late > threshold_s:
            result.stalls.append(Stall(deadline, now))
            deadline = now
        if now >= end:
            break
    return result


def merge(stalls: Iterable[Stall]) -> list[Stall]:
    """The union of stall intervals (of every probe), as disjoint intervals in time order."""
    merged: list[Stall] = []
    for stall in sorted(stalls, key=lambda s: s.start):
        if merged and stall.start <= merged[-1].end:
            merged[-1] = Stall(merged[-1].start, max(merged[-1].end, stall.end))
        else:
            merged.append(stall)
    return merged


def stalled_within(start: float, end: float, merged: Sequence[Stall]) -> float:
    """Time of the (merged, disjoint) stalls inside [start, end], s."""
    return sum(max(0.0, min(end, s.end) - max(start, s.start)) for s in merged)


@dataclass(frozen=True)
class GapVerdict:
    """The gaps between driving Commands longer than the limit, split by their cause.

    Attributes
    ----------
    host : int
        Gaps within the limit once the host's stalled time inside them is taken out.
    software : list of (float, float)
        The others: (time the gap ended, s; its length, s).
    """

    host: int
    software: list[tuple[float, float]]


def split_gaps(times: Sequence[float], driving: Sequence[bool], limit_s: float,
               stalls: Iterable[Stall]) -> GapVerdict:
    """Charge each gap between consecutive driving Commands longer than ``limit_s`` to the
    host or to the software.

    Parameters
    ----------
    times : sequence of float
        Arrival times of the Commands on the device, s, in order.
    driving : sequence of bool
        Each Command's ENABLE (a disarmed host sends only keep-alives: not gaps).
    limit_s : float
        The longest acceptable gap, s (the stress run: 3 sample periods).
    stalls : iterable of Stall
        What the host's probes saw (any CPU).
    """
    t = np.asarray(times, dtype=float)
    on = np.asarray(driving, dtype=bool)
    if t.size < 2:
        return GapVerdict(0, [])
    gaps = np.diff(t)
    long_gaps = np.flatnonzero((gaps > limit_s) & on[1:] & on[:-1])
    merged = merge(stalls)
    host, software = 0, []
    for i in long_gaps:
        own = gaps[i] - stalled_within(t[i], t[i + 1], merged)
        if own > limit_s:
            software.append((float(t[i + 1]), float(gaps[i])))
        else:
            host += 1
    return GapVerdict(host, software)
