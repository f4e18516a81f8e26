"""Quadrature encoder hardware counters: what a device register holds, and how the host unwraps it.

Device side (emulator): ``register = (floor(sign * angle / step) + offset_counts) mod 2**bits``
with ``step = 2 pi / counts_per_rev``. Host side: :class:`CounterUnwrapper` turns successive
register readings into a continuous count and ``angle = sign * (count - zero) * step +
angle_at_zero``, where :meth:`CounterUnwrapper.calibrate` sets ``zero`` and ``angle_at_zero``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from rotpend_ros.core.wrapping import wrap_delta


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
        return 2.0 * math.pi / self.counts_per_rev

    @property
    def modulus(self) -> int:
        """Number of distinct register values, 2**counter_bits."""
        return 1 << self.counter_bits

    def angle_to_count(self, angle_rad: float) -> int:
        """Continuous (unwrapped) count at ``angle_rad``: quantised, signed, offset."""
        return math.floor(self.sign * angle_rad / self.step_rad) + self.offset_counts

    def angle_to_counter(self, angle_rad: float) -> int:
        """Register value at ``angle_rad``: the continuous count modulo 2**counter_bits."""
        return self.angle_to_count(angle_rad) % self.modulus

    def quantise(self, angle_rad: float) -> float:
        """The angle in rad the host reads back at ``angle_rad`` with zero = offset_counts."""
        return self.sign * (self.angle_to_count(angle_rad) - self.offset_counts) * self.step_rad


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
        return ch.sign * (count - self.zero) * ch.step_rad + self.angle_at_zero

    def calibrate(self, raw: int, angle_at_raw: float) -> None:
        """Make the reading ``raw`` (taken now) map to ``angle_at_raw`` rad.

        At start-up the pendulum hangs at rest, so its reading maps to pi; the arm's to 0.
        """
        self.zero = self.update(raw)
        self.angle_at_zero = float(angle_at_raw)
