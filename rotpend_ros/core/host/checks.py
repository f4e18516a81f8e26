"""The driver's checks on the encoder counters: stall protection (a large command that does not
move the arm) and rest (every counter still for a window of device time)."""
from __future__ import annotations

from rotpend_ros.core.wrapping import wrap_delta


class StallCheck:
    """Stall protection, as a drive's: a large command that does not move the arm.

    A blocked arm, or an arm encoder that stopped counting (the arm-limit check cannot see an
    arm it does not see move), meets a command of at least ``volts`` for ``duration`` s of
    device time with the arm counter's span (largest minus smallest) within ``counts``. In
    swing-up and catch the arm moves many counts within a few samples of any such command.

    Parameters
    ----------
    volts : float
        Smallest command magnitude that counts, V (0: the check is off).
    duration : float
        Device time the large command may meet a still counter, s.
    counts : int
        Counter span that still counts as still.
    """

    def __init__(self, volts: float, duration: float, counts: int) -> None:
        self.volts, self.duration, self.counts = volts, duration, counts
        self._since: float | None = None
        self._low = self._high = 0

    def update(self, volts: float, arm_count: int, device_t: float) -> str:
        """One sample: the command being driven (V, 0 when not driving), the arm's unwrapped
        count and the device time (s); the fault's reason once stalled, else ''."""
        if self.volts <= 0.0 or abs(volts) < self.volts:
            self._since = None
            return ''
        low, high = min(self._low, arm_count), max(self._high, arm_count)
        if self._since is None or high - low > self.counts:  # it moved: a new window
            self._since, self._low, self._high = device_t, arm_count, arm_count
            return ''
        self._low, self._high = low, high
        held = device_t - self._since
        if held < self.duration:
            return ''
        self._since = None
        return (f'{abs(volts):.2f} V for {held:.3f} s with the arm counter within '
                f'{self.counts} counts (arm blocked or its encoder frozen)')


class RestCheck:
    """Whether every counter stayed still (within ``tolerance`` counts) for ``duration`` s
    of device time; a movement restarts the window and keeps the reason.

    Parameters
    ----------
    names : sequence of str
        Joint names, for the reason text.
    bits : int
        Counter width (readings are compared modulo 2**bits).
    duration : float
        Rest window, s (0: the first reading is at rest).
    tolerance : int
        Largest spread of a counter within the window, counts.
    """

    def __init__(self, names: tuple[str, ...], bits: int, duration: float,
                 tolerance: int) -> None:
        self.names, self.bits, self.duration, self.tolerance = names, bits, duration, tolerance
        self.reason = ''
        self.restarts = 0
        self._start_t: float | None = None
        self._first: tuple[int, ...] = ()
        self._lo: list[int] = []
        self._hi: list[int] = []

    def update(self, counts: tuple[int, ...], t: float) -> bool:
        """Take one reading at device time ``t`` (s); True once at rest for the window."""
        if self._start_t is None:
            self._restart(counts, t)
        for i, (raw, first) in enumerate(zip(counts, self._first)):
            d = wrap_delta(raw, first, self.bits)
            self._lo[i], self._hi[i] = min(self._lo[i], d), max(self._hi[i], d)
            if self._hi[i] - self._lo[i] > self.tolerance:
                self.reason = (f'{self.names[i]} moved {self._hi[i] - self._lo[i]} counts within '
                               f'{t - self._start_t:.3f} s')
                self.restarts += 1
                self._restart(counts, t)
                break
        return t - self._start_t >= self.duration

    def _restart(self, counts: tuple[int, ...], t: float) -> None:
        self._start_t, self._first = t, tuple(counts)
        self._lo, self._hi = [0] * len(counts), [0] * len(counts)
