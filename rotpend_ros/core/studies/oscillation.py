"""Period and decay of a free oscillation from a sampled signal (paper reproductions)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotpend_ros.core.plants.base import Array


@dataclass(frozen=True)
class Oscillation:
    """Measured free oscillation.

    Attributes
    ----------
    period : float or None
        Mean time between upward zero crossings, s (None: fewer than two crossings).
    amplitude_ratio : float or None
        Mean ratio of successive positive peaks (one period apart); < 1 decays.
    damping_ratio : float or None
        zeta from the logarithmic decrement delta = -ln(ratio): delta / sqrt(4 pi^2 + delta^2).
    first_peak : float
        Largest ``|signal|``, same unit as the signal.
    """

    period: float | None
    amplitude_ratio: float | None
    damping_ratio: float | None
    first_peak: float


def upward_crossings(t: Array, y: Array) -> Array:
    """Times (s) at which ``y`` crosses zero going up, linearly interpolated."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    i = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def positive_peaks(y: Array) -> Array:
    """Largest value between successive upward crossings (one per cycle)."""
    y = np.asarray(y, dtype=float)
    up = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    return np.array([y[a:b].max() for a, b in zip(up[:-1], up[1:])])


def measure(t: Array, y: Array) -> Oscillation:
    """Period, decay and peak of the oscillation of ``y`` about zero."""
    crossings = upward_crossings(t, y)
    period = float(np.mean(np.diff(crossings))) if len(crossings) >= 2 else None
    peaks = positive_peaks(y)
    ratio = zeta = None
    if len(peaks) >= 2 and np.all(peaks > 0):
        ratio = float(np.mean(peaks[1:] / peaks[:-1]))
        delta = -math.log(ratio)
        zeta = delta / math.sqrt(4.0 * math.pi ** 2 + delta ** 2)
    return Oscillation(period, ratio, zeta, float(np.max(np.abs(y))))
