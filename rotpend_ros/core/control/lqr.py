"""Discrete LQR balance design with optional one-sample delay compensation.

The Riccati equations are scipy's (``solve_discrete_are``), solved exactly as python-control's
``dlqr`` and ``dlqe`` solve them without slycot (test/test_control_core.py holds the gains and
eigenvalues to python-control's on random systems). Called here directly because importing
python-control (matplotlib.pyplot, scipy.signal) took 1.4 of every node's 2.3 s of start-up
imports; the analysis tools still use python-control.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve, solve_discrete_are

from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig


class LqrDesignError(ValueError):
    """The weights or the plant do not admit an LQR design; the message says why."""


@dataclass(frozen=True)
class LqrDesign:
    """A balance design u_k = -K_x (x_k - x_ref) - K_u u_(k-1).

    Attributes
    ----------
    k_state : (2n,) array
        State gain K_x, V per state unit (rad, rad/s), contract state order.
    k_delay : float
        Gain on the previous command (0 when the delay is not compensated).
    a_d, b_d : arrays
        ZOH discretisation of the volts-input linear model at the design period.
    closed_loop : array
        Closed-loop eigenvalues of the (augmented) discrete system.
    dt : float
        Design sample period, s.
    note : str
        How the gains were designed, for the start-up log ('' for the nominal LQR).
    """

    k_state: Array
    k_delay: float
    a_d: Array
    b_d: Array
    closed_loop: Array
    dt: float
    note: str = ''

    def command(self, error: Array, previous_command: float) -> float:
        """Balance command in volts for state error ``error`` (state units)."""
        return float(-self.k_state @ error - self.k_delay * previous_command)


def is_controllable(a: Array, b: Array, tol: float = 1e-9) -> bool:
    """Kalman rank test on a column-scaled controllability matrix."""
    c = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(a.shape[0])])
    c = c / np.maximum(np.linalg.norm(c, axis=0), 1e-300)
    return bool(np.linalg.matrix_rank(c, tol=tol) == a.shape[0])


def discretise(a: Array, b: Array, dt: float) -> tuple[Array, Array]:
    """Zero-order-hold discretisation: exp([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]].

    The one ZOH of the package (balance design and the serial swing-up's time-varying LQR).
    Hand-written because python-control's c2d and scipy's expm cost 12-16 ms per 7x7 call on
    these machines and a time-varying design needs one per sample: scaling and squaring with
    a 12-term Taylor series (0.07 ms), which agrees with c2d to 1e-15.

    Parameters
    ----------
    a : (n, n) array
        Continuous state matrix, 1/s.
    b : (n,) or (n, m) array
        Continuous input matrix.
    dt : float
        Sample period, s.

    Returns
    -------
    a_d : (n, n) array
    b_d : (n, m) array
        (n, 1) for a 1-D ``b``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    n, m_in = b.shape
    m = np.zeros((n + m_in, n + m_in))
    m[:n, :n], m[:n, n:] = a * dt, b * dt
    norm = float(np.linalg.norm(m, 1))
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    m = m / (1 << squarings)
    term, total = np.eye(n + m_in), np.eye(n + m_in)
    for k in range(1, 13):
        term = term @ m / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total[:n, :n], total[:n, n:]


def delay_augmented(a_d: Array, b_d: Array) -> tuple[Array, Array]:
    """Discrete model with state [x_k, u_(k-1)]: the command computed at k acts one sample
    later (the simulator's and driver's timing).  ``b_d`` is (n, 1)."""
    n = a_d.shape[0]
    a = np.zeros((n + 1, n + 1))
    a[:n, :n], a[:n, n:] = a_d, b_d
    b = np.zeros((n + 1, 1))
    b[n, 0] = 1.0
    return a, b


def dare_gain(a: Array, b: Array, q: Array, r: Array, s: Array | None = None
              ) -> tuple[Array, Array, Array]:
    """The discrete algebraic Riccati equation as python-control's ``dare`` (scipy method):
    solution X, gain G = (B'XB + R)^-1 (B'XA + S') and eigenvalues of A - BG.

    Raises
    ------
    ValueError, numpy.linalg.LinAlgError
        A weight is not symmetric, or the solver failed.
    """
    a, b, q, r = (np.array(m, ndmin=2, dtype=float) for m in (a, b, q, r))
    for name, m in (('Q', q), ('R', r)):
        if np.any(m - m.T):
            raise ValueError(f'{name} must be a symmetric matrix')
    x = solve_discrete_are(a, b, q, r, s=s)
    rhs = b.T @ x @ a if s is None else b.T @ x @ a + s.T
    g = solve(b.T @ x @ b + r, rhs)
    return x, g, np.linalg.eigvals(a - b @ g)


def dlqe_gain(a: Array, g: Array, c: Array, qn: Array, rn: Array) -> Array:
    """Steady-state Kalman gain L of x+ = A x + G w, y = C x + v (w ~ QN, v ~ RN), as
    python-control's ``dlqe``: the dual Riccati equation."""
    g = np.array(g, ndmin=2, dtype=float)
    _, lt, _ = dare_gain(np.asarray(a).T, np.asarray(c).T, g @ np.asarray(qn) @ g.T, rn)
    return lt.T


def solve_dlqr(a: Array, b: Array, q: Array, r_weight: float, what: str
               ) -> tuple[Array, Array]:
    """``dlqr`` for a single input: gain row and closed-loop eigenvalues.

    Raises
    ------
    LqrDesignError
        ``what`` named: the solver failed, or the result is not stabilising.
    """
    try:
        n = np.asarray(a).shape[0]
        _, k, eig = dare_gain(a, b, q, np.array([[r_weight]]), np.zeros((n, 1)))
    except (ValueError, np.linalg.LinAlgError) as err:
        raise LqrDesignError(f'{what} design failed: {err}') from err
    if not np.all(np.abs(eig) < 1.0):
        raise LqrDesignError(f'{what} design is not stabilising (check the weights)')
    return np.asarray(k).ravel(), np.asarray(eig)


def design_lqr(rig: Rig, q_eq: Array, q_weights: Array, r_weight: float, dt: float,
               delay_samples: int = 1) -> LqrDesign:
    """Discrete LQR at the equilibrium ``q_eq`` for sample period ``dt`` (s).

    With ``delay_samples == 1`` the design model is augmented with the previous command, which
    is what a plant that applies each command one sample late (the simulator's and driver's
    timing) actually is; the resulting law feeds back that previous command too.

    Raises
    ------
    LqrDesignError
        Bad weights, an uncontrollable linearisation, or a failing Riccati solve.
    """
    n2 = 2 * rig.n_dof
    q_weights = np.asarray(q_weights, dtype=float)
    if q_weights.shape != (n2,) or np.any(q_weights < 0) or not np.all(np.isfinite(q_weights)):
        raise LqrDesignError(f'q_weights needs {n2} finite non-negative values, got {q_weights}')
    if not (np.isfinite(r_weight) and r_weight > 0):
        raise LqrDesignError(f'r_weight must be positive, got {r_weight}')
    if delay_samples not in (0, 1):
        raise LqrDesignError('delay_samples must be 0 or 1')
    a, b = rig.linearise(q_eq)
    if not is_controllable(a, b):
        raise LqrDesignError(f'linearisation at {list(q_eq)} is not controllable')
    a_d, b_d = discretise(a, b, dt)
    q = np.diag(q_weights)
    if delay_samples:
        a_d_aug, b_d_aug = delay_augmented(a_d, b_d)
        q = np.block([[q, np.zeros((n2, 1))], [np.zeros((1, n2)), np.zeros((1, 1))]])
    else:
        a_d_aug, b_d_aug = a_d, b_d
    k, eig = solve_dlqr(a_d_aug, b_d_aug, q, r_weight, 'LQR')
    return LqrDesign(k_state=k[:n2], k_delay=float(k[n2]) if delay_samples else 0.0,
                     a_d=a_d, b_d=b_d, closed_loop=np.asarray(eig), dt=dt)
