"""Small timing statistics for diagnostics and benchmarks."""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np


def percentile_ms(samples_s: Iterable[float], q: float) -> float:
    """The ``q``-th percentile of durations given in seconds, in milliseconds (NaN if empty)."""
    data = np.fromiter(samples_s, dtype=float)
    return float(np.percentile(data, q) * 1e3) if data.size else float('nan')


#: late samples are a WARN when more than this share of a diagnostics period's samples was late
LATE_WARN_FRACTION = 0.05
#: and at most one such WARN (and its INFO) in this long, s: a host that stays busy flickers
#: around the threshold
LATE_WARN_INTERVAL_S = 60.0


class LateShare:
    """The share of late samples per diagnostics period, against :data:`LATE_WARN_FRACTION`.

    A late sample on a shared host is a figure, not news: the nodes report the share in
    their diagnostics every period and log a WARN only when it rises above the threshold
    (again only after it fell below half of it, and at most once per
    :data:`LATE_WARN_INTERVAL_S`), an INFO when it falls.
    """

    def __init__(self, threshold: float = LATE_WARN_FRACTION,
                 interval_s: float = LATE_WARN_INTERVAL_S) -> None:
        self.threshold = threshold
        self.interval_s = interval_s
        self.above = False
        self.fraction = 0.0
        self.rises = 0
        self._late = 0
        self._total = 0
        self._warned_at = -math.inf
        self._reported = False

    def update(self, late_total: int, samples_total: int, now: float) -> str:
        """The counters' totals at ``now`` (s); returns 'rose', 'fell' or '' (nothing to
        log: no crossing, or one within the interval of the last WARN)."""
        late, total = late_total - self._late, samples_total - self._total
        self._late, self._total = late_total, samples_total
        if total <= 0:
            return ''  # no samples this period (a paused rig): nothing to say either way
        self.fraction = late / total
        if self.fraction > self.threshold and not self.above:
            self.above = True
            self.rises += 1
            if now - self._warned_at >= self.interval_s:
                self._warned_at, self._reported = now, True
                return 'rose'
            return ''
        if self.fraction <= self.threshold / 2.0 and self.above:
            self.above = False
            if self._reported:
                self._reported = False
                return 'fell'
        return ''

    def text(self, what: str) -> str:
        """The log line of a crossing, e.g. ``what`` = 'joint_states samples'."""
        if self.above:
            return (f'{self.fraction:.1%} of the last period\'s {what} were late (over '
                    f'{self.threshold:.0%}): the host is overloaded or stalled; the share is in '
                    f'the diagnostics every second (late_fraction; this WARN at most once in '
                    f'{self.interval_s:g} s)')
        return f'late {what} back under {self.threshold / 2.0:.1%}'
