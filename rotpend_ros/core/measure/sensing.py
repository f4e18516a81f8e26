"""What the controller gets to see: quantised encoder angles and estimated velocities.

Both simulator_node and driver_node publish through :class:`JointEstimator`, so a controller
sees the same signal quality from the simulator as from a rig.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.measure.encoder import angle_to_count, count_to_angle
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.schema import spec


@dataclass(frozen=True)
class SensingParams:
    """Encoder and estimator settings shared by simulator and driver."""

    counts_per_rev: int = field(default=2048, metadata=spec(
        'encoder counts per revolution after quadrature decoding', 'counts', 16, 1 << 24))
    velocity_cutoff_hz: float = field(default=50.0, metadata=spec(
        'cut-off of the low-pass filtered-difference velocity estimator', 'Hz', 0.1, 10000.0))
    noise_std_rad: float = field(default=0.0, metadata=spec(
        'simulator only: Gaussian angle noise before quantisation', 'rad', 0.0, 1.0))
    seed: int = field(default=1, metadata=spec('simulator only: noise seed', '', 0, 2 ** 31))


def quantise(angle: Array | float, counts_per_rev: int, reference: Array | float = 0.0) -> Array:
    """Angle as an incremental encoder reports it: whole counts away from ``reference`` (rad).

    The encoder is calibrated at ``reference`` (the pendulum at pi when calibrated hanging):
    the count is core/measure/encoder.py's model, the same the device emulator puts on the wire.
    """
    counts = (angle_to_count(angle, counts_per_rev)
              - angle_to_count(reference, counts_per_rev))
    return np.asarray(reference, dtype=float) + count_to_angle(counts, counts_per_rev)


class VelocityEstimator:
    """First-order low-pass filtered backward difference, one per joint.

    v_k = a v_(k-1) + (1 - a) (p_k - p_(k-1)) / dt with a = exp(-2 pi f_c dt).  A quantised
    encoder makes the raw difference jump by a whole count per sample (3 rad/s at 1 kHz and 2048
    counts), so the filter trades that noise for a lag of about 1 / (2 pi f_c) s.  Hand-written:
    this is a two-line recursion that must run one sample at a time inside a real-time loop.
    """

    def __init__(self, n: int, cutoff_hz: float) -> None:
        self.cutoff_hz = cutoff_hz
        self._last: Array | None = None
        self._last_t: float | None = None
        self.velocity = np.zeros(n)

    def reset(self, position: Array, t: float, velocity: Array | None = None) -> None:
        """Start from a known position (rad) and, optionally, velocity (rad/s)."""
        self._last = np.array(position, dtype=float)
        self._last_t = t
        self.velocity = (np.zeros_like(self._last) if velocity is None
                         else np.array(velocity, dtype=float))

    def update(self, position: Array, t: float) -> Array:
        """Feed the angles (rad) sampled at time ``t`` (s); returns rad/s."""
        position = np.asarray(position, dtype=float)
        if self._last is None or self._last_t is None or t <= self._last_t:
            if self._last is None:
                self.reset(position, t)
            return self.velocity
        dt = t - self._last_t
        a = math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
        raw = (position - self._last) / dt
        self.velocity = a * self.velocity + (1.0 - a) * raw
        self._last, self._last_t = position, t
        return self.velocity


class JointEstimator:
    """Encoder model (simulator) plus velocity estimate (simulator and driver)."""

    def __init__(self, n: int, p: SensingParams, reference: Array) -> None:
        self.params = p
        self.reference = np.asarray(reference, dtype=float)
        self.velocity = VelocityEstimator(n, p.velocity_cutoff_hz)
        self._rng = np.random.default_rng(p.seed)

    def measure(self, true_positions: Array) -> Array:
        """Quantised (and optionally noisy) angles of the true joint angles (rad)."""
        angles = np.asarray(true_positions, dtype=float)
        if self.params.noise_std_rad > 0.0:
            angles = angles + self._rng.normal(0.0, self.params.noise_std_rad, angles.shape)
        return quantise(angles, self.params.counts_per_rev, self.reference)

    def sample(self, true_positions: Array, t: float) -> tuple[Array, Array]:
        """Measured angles (rad) and estimated velocities (rad/s) at time ``t``."""
        measured = self.measure(true_positions)
        return measured, self.velocity.update(measured, t).copy()
