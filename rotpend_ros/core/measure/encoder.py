"""Quadrature encoders: the one model of what a counter reports, and how the host reads it back.

One encoder model serves the simulator (core/measure/sensing.py) and the device emulator
(core/device/emulator.py): :func:`angle_to_count` is the count at an angle, ``round(sign * angle /
step)`` with ``step = 2 pi / counts_per_rev``.  Why round and not floor: a quadrature counter
counts the edges crossed since power-up, and where the edges sit relative to the power-up
position is unknown; rounding puts the power-up position in the middle of a count, so the
reading error is within half a count either way and unbiased (floor would model power-up exactly
on an edge, a bias of half a count).  The device register is that count plus its power-up value,
modulo 2**bits.  Host side: :class:`CounterUnwrapper` turns successive register readings into a
continuous count and :func:`count_to_angle` into an angle; :meth:`CounterUnwrapper.calibrate`
maps the start-up reading to :func:`rest_positions` (arm 0, pendulums hanging at pi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from rotpend_ros.core.wrapping import wrap_delta


def count_step(counts_per_rev: int) -> float:
    """Angle of one count, rad."""
    return 2.0 * math.pi / counts_per_rev


def angle_to_count(angle: ArrayLike, counts_per_rev: int, sign: int = 1) -> np.ndarray:
    """Count (float array of whole numbers) an encoder zeroed at angle 0 reports at ``angle``
    (rad): ``round(sign * angle / step)``, see the module docstring for why round."""
    return np.round(sign * np.asarray(angle, dtype=float) / count_step(counts_per_rev))


def count_to_angle(count: ArrayLike, counts_per_rev: int, sign: int = 1) -> np.ndarray:
    """Angle (rad) of a count of an encoder zeroed at angle 0: ``sign * count * step``."""
    return sign * np.asarray(count, dtype=float) * count_step(counts_per_rev)


def rest_positions(n_dof: int) -> np.ndarray:
    """Joint angles at start-up calibration, rad: arm 0, every pendulum hanging at pi."""
    return np.concatenate([[0.0], np.full(n_dof - 1, math.pi)])


@dataclass(frozen=True)
class EncoderChannel:
    """One encoder and the hardware counter it drives.

    Parameters
    ----------
    counts_per_rev : int
        Counts per revolution after quadrature decoding.
    counter_bits : int
        Counter register width in bits, 1..64; the register wraps modulo 2**counter_bits.
    sign : int
        +1 if the counter counts up for a positive (project convention) angle, -1 if down.
    offset_counts : int
        Register value at angle 0 (the power-up value of an incremental encoder's counter).
    """

    counts_per_rev: int = 2048
    counter_bits: int = 16
    sign: int = 1
    offset_counts: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.counts_per_rev, int) or self.counts_per_rev < 1:
            raise ValueError(f'counts_per_rev must be a positive int, got {self.counts_per_rev!r}')
        if not isinstance(self.counter_bits, int) or not 1 <= self.counter_bits <= 64:
            raise ValueError(f'counter_bits must be an int in [1, 64], got {self.counter_bits!r}')
        if self.sign not in (1, -1):
            raise ValueError(f'sign must be +1 or -1, got {self.sign!r}')

    @property
    def step_rad(self) -> float:
        """Angle of one count, rad."""
        return count_step(self.counts_per_rev)

    @property
    def modulus(self) -> int:
        """Number of distinct register values, 2**counter_bits."""
        return 1 << self.counter_bits

    def angle_to_count(self, angle_rad: float) -> int:
        """Continuous (unwrapped) count at ``angle_rad``: quantised, signed, offset."""
        return int(angle_to_count(angle_rad, self.counts_per_rev, self.sign)) + self.offset_counts

    def angle_to_counter(self, angle_rad: float) -> int:
        """Register value at ``angle_rad``: the continuous count modulo 2**counter_bits."""
        return self.angle_to_count(angle_rad) % self.modulus

    def quantise(self, angle_rad: float) -> float:
        """The angle in rad the host reads back at ``angle_rad`` with zero = offset_counts."""
        count = self.angle_to_count(angle_rad) - self.offset_counts
        return float(count_to_angle(count, self.counts_per_rev, self.sign))


class CounterUnwrapper:
    """Turns successive wrapped register readings into a continuous count and angle.

    Between two readings the counter must move less than half its range (2**(bits-1) counts).
    The first reading is taken as the count nearest ``offset_counts``, so before calibration
    ``angle`` is the angle relative to the channel's nominal zero.

    Parameters
    ----------
    channel : EncoderChannel
        Counts per revolution, counter width, sign and nominal zero.
    """

    def __init__(self, channel: EncoderChannel) -> None:
        self.channel = channel
        self.count: int | None = None
        self.zero = channel.offset_counts
        self.angle_at_zero = 0.0
        self.max_step = 0

    def update(self, raw: int) -> int:
        """Take a register reading; return the continuous count.

        Raises
        ------
        ValueError
            If ``raw`` is not a register value in [0, 2**counter_bits).
        """
        if not isinstance(raw, int) or not 0 <= raw < self.channel.modulus:
            raise ValueError(f'raw counter {raw!r} outside [0, {self.channel.modulus})')
        bits = self.channel.counter_bits
        if self.count is None:
            self.count = self.zero + wrap_delta(raw, self.zero, bits)
        else:
            step = wrap_delta(raw, self.count, bits)
            self.max_step = max(self.max_step, abs(step))
            self.count += step
        return self.count

    @property
    def angle(self) -> float:
        """Continuous angle of the latest reading, rad (NaN before the first)."""
        return math.nan if self.count is None else self.count_to_angle(self.count)

    def count_to_angle(self, count: int) -> float:
        """Angle of a continuous count, rad."""
        ch = self.channel
        return float(count_to_angle(count - self.zero, ch.counts_per_rev, ch.sign)
                     + self.angle_at_zero)

    def calibrate(self, raw: int, angle_at_raw: float) -> None:
        """Make the reading ``raw`` (taken now) map to ``angle_at_raw`` rad.

        At start-up the pendulum hangs at rest, so its reading maps to pi; the arm's to 0.
        """
        self.zero = self.update(raw)
        self.angle_at_zero = float(angle_at_raw)
