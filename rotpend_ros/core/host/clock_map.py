"""Device clock to host clock: the instant a sample was taken, in host time, with drift.

A Feedback carries the device's timestamp of its sampling instant; the host sees it later, by
the link's latency plus whatever its own scheduling adds (0.1 ms on a quiet machine, tens of
ms under load).  Stamping joint_states with the arrival time passes that jitter on to every
velocity and recording; stamping with the device clock alone drifts from host time by the
oscillator's error (tens to hundreds of ppm).  :class:`ClockMap` fits ``host = a + b device``
over a sliding window through the lower envelope of the arrivals (the least-delayed one of each
stretch), which is the minimum-delay filter of clock synchronisation (NTP, PTP): delays are
never negative, so the earliest arrivals carry the clock relation.

No library offers this for one stream of (device, arrival) pairs; it is a least-squares line
(numpy) through per-stretch minima.  :class:`DeviceClock` first turns the device's wrapping
u32 microsecond timestamps into continuous seconds.
"""
from __future__ import annotations

import math

import numpy as np

from rotpend_ros.core.wrapping import wrap_delta

#: stretches of the window whose least-delayed arrivals define the envelope line
ENVELOPE_BINS = 16


def _percentile_99(values: np.ndarray) -> float:
    """``np.percentile(values, 99)`` (its linear rule) from two order statistics by
    ``np.partition``: the same figure at a fifth of the cost on the fit's 4096 residuals."""
    position = 0.99 * (len(values) - 1)
    low = int(position)
    high = min(low + 1, len(values) - 1)
    part = np.partition(values, (low, high))
    return float(part[low] + (part[high] - part[low]) * (position - low))


class ClockMap:
    """Maps continuous device time (s) to host monotonic time (s) of the same instant.

    Parameters
    ----------
    window : int
        Pairs kept for the fit (the newest ones).
    refit_every : int
        Pairs between two fits.
    min_pairs : int
        Pairs before the slope is estimated; until then the slope is 1 and the offset the
        smallest arrival delay seen.
    """

    def __init__(self, window: int = 4096, refit_every: int = 64, min_pairs: int = 256) -> None:
        self.window = window
        self.refit_every = refit_every
        self.min_pairs = min_pairs
        self.reset()

    def reset(self) -> None:
        """Forget everything (a device restart: its clock started again)."""
        self._device = np.zeros(self.window)
        self._host = np.zeros(self.window)
        self._count = 0
        self._origin: float | None = None  # device time of the first pair (conditioning)
        self.slope = 1.0
        self.offset = math.inf  # host - slope * (device - origin), at the envelope
        self.jitter_p99 = 0.0
        self._last_mapped = -math.inf
        self._last_device = math.nan

    @property
    def pairs(self) -> int:
        """Pairs seen since the last reset."""
        return self._count

    @property
    def drift_ppm(self) -> float:
        """Host seconds per device second minus one, ppm (a device clock that runs fast
        gives a negative figure)."""
        return (self.slope - 1.0) * 1e6

    def update(self, device_t: float, host_arrival: float) -> float:
        """Take one sample's device time and host arrival time (s); return its host stamp.

        The stamps returned are strictly increasing for increasing device times.
        """
        if self._origin is None:
            self._origin = device_t
        rel = device_t - self._origin
        i = self._count % self.window
        self._device[i], self._host[i] = rel, host_arrival
        self._count += 1
        if self._count < self.min_pairs:
            self.offset = min(self.offset, host_arrival - rel)
        elif self._count % self.refit_every == 0 or self._count == self.min_pairs:
            self._fit()
        else:
            # Between fits a new least-delayed arrival still lowers the envelope at once.
            self.offset = min(self.offset, host_arrival - self.slope * rel)
        mapped = self.offset + self.slope * rel
        mapped = max(mapped, self._last_mapped + 1e-9)
        self._last_mapped = mapped
        self._last_device = device_t
        return mapped

    def host_time(self, device_t: float) -> float:
        """Host time of a device instant under the current fit (no update), s."""
        if self._origin is None:
            raise ValueError('no device time seen yet')
        return self.offset + self.slope * (device_t - self._origin)

    def _fit(self) -> None:
        """Line through the least-delayed arrival of each of ``ENVELOPE_BINS`` stretches of
        the window: stalls, bursts and a late sender only ever add delay, so the minima lie on
        the clock relation plus the smallest latency."""
        n = min(self._count, self.window)
        # In device-time order each stretch is one slice (a ring holds the newest pairs out of
        # order): the fit costs O(n) instead of a mask per stretch (1.5 ms every 64 samples of
        # a 1 kHz I/O thread, late publishes included, before).
        order = np.argsort(self._device[:n], kind='stable')
        dev, host = self._device[:n][order], self._host[:n][order]
        delay = host - dev
        edges = np.linspace(dev[0], dev[-1], ENVELOPE_BINS + 1)
        # stretch b: edges[b] <= dev < edges[b + 1], the last one closed at the maximum
        starts = np.searchsorted(dev, edges[:-1], side='left').tolist() + [n]
        picks = [a + int(np.argmin(delay[a:b])) for a, b in zip(starts[:-1], starts[1:])
                 if b > a]
        if len(picks) < 2:
            return
        slope, intercept = np.polyfit(dev[picks], host[picks], 1)
        residual = host - (intercept + slope * dev)
        floor = float(residual.min())
        self.slope = float(slope)
        self.offset = float(intercept) + floor
        self.jitter_p99 = _percentile_99(residual) - floor

    def report(self) -> dict[str, float]:
        """Host minus device time at the latest sample (s), drift, arrival jitter above the
        envelope, for diagnostics."""
        offset = self._last_mapped - self._last_device if self._count else 0.0
        return {'clock_offset_s': offset, 'clock_drift_ppm': self.drift_ppm,
                'clock_jitter_p99_ms': self.jitter_p99 * 1e3, 'clock_pairs': self._count}


class DeviceClock:
    """Device timestamps (u32 microseconds, wrapping) as continuous seconds."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._us = 0

    def update(self, timestamp_us: int) -> float:
        """Continuous device time in s of a new timestamp."""
        if self._last is None:
            self._us = timestamp_us
        else:
            self._us += wrap_delta(timestamp_us, self._last, 32)
        self._last = timestamp_us
        return self._us * 1e-6
