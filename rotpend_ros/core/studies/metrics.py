"""Figures of merit of a swing-up and balance run, shared by the demo, tests and Monte Carlo."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from rotpend_ros.core.wrapping import wrap_angle


@dataclass(frozen=True)
class BalanceSummary:
    """What a user wants to know about a run.

    Attributes
    ----------
    balanced : bool
        The pendulums ended within ``tolerance_deg`` of the target and stayed there for
        ``hold_s`` seconds (or until the end of the run, when shorter but non-empty).
    time_to_balance_s : float or None
        First entry into balance mode, s.
    time_to_settle_s : float or None
        Time after which every pendulum error stays within tolerance to the end, s.
    max_abs_arm_deg : float
        Largest arm excursion, deg.
    rms_pendulum_deg : float or None
        RMS pendulum error after settling, deg.
    held_s : float
        How long the pendulums stayed within tolerance at the end of the run, s.
    """

    balanced: bool
    time_to_balance_s: float | None
    time_to_settle_s: float | None
    max_abs_arm_deg: float
    rms_pendulum_deg: float | None
    held_s: float

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def summarise(t: np.ndarray, positions: np.ndarray, modes: np.ndarray, target: np.ndarray,
              tolerance_deg: float = 2.0, hold_s: float = 10.0) -> BalanceSummary:
    """Summarise a run from sample times (s), joint positions (rad) and modes."""
    t = np.asarray(t, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if len(t) == 0:
        return BalanceSummary(False, None, None, 0.0, None, 0.0)
    errors = np.degrees(np.abs(wrap_angle(positions[:, 1:] - np.asarray(target))))
    worst = errors.max(axis=1)
    inside = worst <= tolerance_deg
    in_balance = np.flatnonzero(np.asarray(modes) == 'balance')
    time_to_balance = float(t[in_balance[0]]) if len(in_balance) else None
    outside = np.flatnonzero(~inside)
    settle_index = 0 if len(outside) == 0 else int(outside[-1]) + 1
    settled = settle_index < len(t)
    time_to_settle = float(t[settle_index]) if settled else None
    held = float(t[-1] - t[settle_index]) if settled else 0.0
    rms = (float(math.sqrt(np.mean(errors[settle_index:] ** 2))) if settled else None)
    balanced = settled and held >= hold_s - 1e-9
    return BalanceSummary(balanced, time_to_balance, time_to_settle,
                          float(np.degrees(np.max(np.abs(positions[:, 0])))), rms, held)
