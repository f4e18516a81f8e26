"""Modular arithmetic: wrapping hardware counters, sequence numbers and angles.

The one home of angle wrapping: every module that compares an angle modulo a turn calls
:func:`wrap_angle` (or :func:`wrap_deg` for figures in degrees).
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def wrap_delta(new: int, old: int, bits: int) -> int:
    """Signed distance from ``old`` to ``new`` on a ``bits``-bit wrapping counter.

    Parameters
    ----------
    new, old : int
        Counter values (any integers; only their residues modulo 2**bits matter).
    bits : int
        Counter width in bits.

    Returns
    -------
    int
        The representative of ``new - old`` modulo 2**bits in [-2**(bits-1), 2**(bits-1)).
    """
    half = 1 << (bits - 1)
    return ((new - old + half) & ((1 << bits) - 1)) - half


def wrap_angle(angle: ArrayLike) -> np.ndarray:
    """Angle (rad, scalar or array) wrapped to [-pi, pi) rad."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def wrap_float(angle: float) -> float:
    """:func:`wrap_angle` for one float (the same floor-modulo arithmetic, without numpy's
    per-call cost on the per-sample paths), rad."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def wrap_deg(angle_rad: ArrayLike) -> np.ndarray:
    """Angle given in rad, wrapped to [-180, 180) and returned in degrees."""
    return np.degrees(wrap_angle(angle_rad))
