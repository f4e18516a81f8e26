"""Fixed-step Runge-Kutta 4 integration with the input held over the step (zero-order hold).

Hand-written because a real-time simulator needs a fixed, bounded cost per sample and an input
held constant across the sample; scipy's adaptive solvers serve as the accuracy reference in the
tests instead.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from rotpend_ros.core.plants.base import Array

Derivative = Callable[[Array], Array]


def rk4_step(f: Derivative, x: Array, dt: float) -> Array:
    """One classical RK4 step of dx/dt = f(x) over ``dt`` seconds."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(f: Derivative, x: Array, dt: float, substeps: int = 1) -> Array:
    """Advance ``x`` by ``dt`` seconds in ``substeps`` equal RK4 steps."""
    h = dt / substeps
    x = np.asarray(x, dtype=float)
    for _ in range(substeps):
        x = rk4_step(f, x, h)
    return x
