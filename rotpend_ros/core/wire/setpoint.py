"""Units of the link that both ends share: motor current in mA on the wire, A everywhere else.

The host driver (set-points it sends, currents it reads) and the device emulator (currents it
reports, limits it applies) convert through these, so the unit lives in one place.
"""
from __future__ import annotations

import math

from rotpend_ros.core.wire.messages import I16_RANGE

#: milliamperes per ampere of a current on the wire
MA_PER_A = 1000.0


def amps_to_ma(amps: float) -> int:
    """Current (A) as the i16 mA a Feedback or a current set-point carries (rounded, clamped)."""
    return int(max(I16_RANGE[0], min(I16_RANGE[1], round(amps * MA_PER_A))))


def ma_to_amps(milliamps: float) -> float:
    """Current on the wire (mA) in A."""
    return milliamps / MA_PER_A


def current_limit_ma(limit_amps: float) -> int:
    """Largest whole-mA magnitude within a current limit of ``limit_amps`` A (i16 at most)."""
    return min(I16_RANGE[1], int(math.floor(limit_amps * MA_PER_A)))
