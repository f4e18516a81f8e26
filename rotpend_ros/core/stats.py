"""Small timing statistics for diagnostics and benchmarks."""
from __future__ import annotations

from typing import Iterable

import numpy as np


def percentile_ms(samples_s: Iterable[float], q: float) -> float:
    """The ``q``-th percentile of durations given in seconds, in milliseconds (NaN if empty)."""
    data = np.fromiter(samples_s, dtype=float)
    return float(np.percentile(data, q) * 1e3) if data.size else float('nan')
