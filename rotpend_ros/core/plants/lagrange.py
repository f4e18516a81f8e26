"""Velocity forces of a Lagrangian system from the derivatives of its mass matrix.

For kinetic energy 1/2 qd' M(q) qd the Euler-Lagrange equations give the Coriolis and
centrifugal forces

    c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k,

so a plant that writes M(q) and dM/dq once gets c(q, qd) without a second, error-prone
hand expansion (energy conservation in the tests checks the pair).
"""
from __future__ import annotations

import numpy as np

from rotpend_ros.core.plants.base import Array


def velocity_forces_from_mass_derivatives(dm: Array, qd: Array) -> Array:
    """Coriolis and centrifugal forces c(q, qd), N m.

    Parameters
    ----------
    dm : (n, n, n) array
        ``dm[k] = dM/dq_k`` at the current q, kg m^2/rad.
    qd : (n,) array
        Joint rates, rad/s.
    """
    qd = np.asarray(qd, dtype=float)
    # w[k, i] = sum_j dM_ij/dq_k qd_j: then (dM/dt) qd = qd @ w and the gradient term is
    # w @ qd (one small matmul; this runs at every integrator stage).
    w = dm @ qd
    return qd @ w - 0.5 * (w @ qd)
