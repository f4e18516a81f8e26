"""The figures of merit of a run from hanging rest (the leaderboard's rows)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np

from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.wrapping import wrap_angle

#: success: every pendulum within this of its target ...
TOLERANCE_DEG = 2.0
#: ... held for at least this long to the end of the run, with no fault
HOLD_S = 5.0
#: the steady-balance figures are taken over the last this many seconds of a run
STEADY_WINDOW_S = 2.0


@dataclass(frozen=True)
class Performance:
    """Figures of merit of one run (angles in deg, commands in V, times in s).

    Attributes
    ----------
    success : bool
        Every pendulum within ``TOLERANCE_DEG`` of its target from ``settle_s`` to the end,
        at least ``HOLD_S`` s, and no fault.
    settle_s : float or None
        Time from which every pendulum stays within tolerance to the end of the run.
    balance_s : float or None
        First entry into balance mode.
    peak_volts : float
        Largest ``|u|``.
    energy : float
        Integral of u^2 dt, V^2 s.
    smoothness : float or None
        RMS of the per-sample command change in balance mode, V.
    max_step_steady : float or None
        Largest per-sample ``|du|`` in the steady window, V.
    arm_excursion_deg : float
        Largest ``|arm angle|``.
    arm_return_s : float or None
        Time after the last entry into balance from which the arm stays within
        ``TOLERANCE_DEG`` of its zero to the end.
    rms_pendulum_deg, arm_error_deg, rms_volts : float or None
        Steady balance (the last ``STEADY_WINDOW_S`` s, when the run succeeded): RMS of the
        pendulum errors, RMS arm error from zero, RMS command.
    """

    success: bool
    settle_s: float | None
    balance_s: float | None
    peak_volts: float
    energy: float
    smoothness: float | None
    max_step_steady: float | None
    arm_excursion_deg: float
    arm_return_s: float | None
    rms_pendulum_deg: float | None
    arm_error_deg: float | None
    rms_volts: float | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else 0.0


def _stays_from(t: np.ndarray, inside: np.ndarray) -> int | None:
    """Index from which ``inside`` holds to the end (None: not even the last sample)."""
    outside = np.flatnonzero(~inside)
    start = 0 if outside.size == 0 else int(outside[-1]) + 1
    return start if start < len(t) else None


def performance(t: Array, x: Array, volts: Array, modes: Sequence[str], target: Array,
                dt: float, tolerance_deg: float = TOLERANCE_DEG, hold_s: float = HOLD_S,
                steady_window_s: float = STEADY_WINDOW_S) -> Performance:
    """The figures of merit of a run from its samples.

    Parameters
    ----------
    t : (N,) array
        Sample times, s.
    x : (N, 2n) array
        True states, rad and rad/s, contract order.
    volts : (N,) array
        Command computed at each sample, V.
    modes : (N,) sequence of str
        Controller mode at each sample.
    target : (n - 1,) array
        Pendulum angles of the balance equilibrium, rad.
    dt : float
        Nominal sample period (energy integral), s.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    volts = np.asarray(volts, dtype=float)
    modes = np.asarray(modes)
    n = len(np.atleast_1d(target)) + 1
    if t.size == 0:
        return Performance(False, None, None, 0.0, 0.0, None, None, 0.0, None, None, None,
                           None)
    errors = np.degrees(np.abs(wrap_angle(x[:, 1:n] - np.asarray(target, dtype=float))))
    worst = errors.max(axis=1)
    settle = _stays_from(t, worst <= tolerance_deg)
    faulted = bool(np.any(modes == 'fault'))
    held = float(t[-1] - t[settle]) if settle is not None else 0.0
    success = settle is not None and not faulted and held >= hold_s - 1e-9
    balance = np.flatnonzero(modes == 'balance')
    in_balance = modes == 'balance'
    du = np.diff(volts)
    both = in_balance[1:] & in_balance[:-1]
    smoothness = _rms(du[both]) if np.any(both) else None
    arm_deg = np.degrees(x[:, 0])
    arm_return = None
    entries = np.flatnonzero(in_balance[1:] & ~in_balance[:-1]) + 1
    if balance.size:
        last_entry = int(entries[-1]) if entries.size else int(balance[0])
        start = _stays_from(t[last_entry:], np.abs(arm_deg[last_entry:]) <= tolerance_deg)
        if start is not None:
            arm_return = float(t[last_entry + start] - t[last_entry])
    steady = {'max_step_steady': None, 'rms_pendulum_deg': None, 'arm_error_deg': None,
              'rms_volts': None}
    if success:
        window = t >= t[-1] - steady_window_s + 1e-12
        idx = np.flatnonzero(window)
        steady = {'max_step_steady': float(np.max(np.abs(du[idx[1:] - 1]))) if idx.size > 1
                  else 0.0,
                  'rms_pendulum_deg': _rms(errors[window]),
                  'arm_error_deg': _rms(arm_deg[window]),
                  'rms_volts': _rms(volts[window])}
    return Performance(
        success=bool(success), settle_s=float(t[settle]) if settle is not None else None,
        balance_s=float(t[balance[0]]) if balance.size else None,
        peak_volts=float(np.max(np.abs(volts))), energy=float(np.sum(volts ** 2) * dt),
        smoothness=smoothness, arm_excursion_deg=float(np.max(np.abs(arm_deg))),
        arm_return_s=arm_return, **steady)
