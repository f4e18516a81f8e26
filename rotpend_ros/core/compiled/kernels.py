"""Compiled right-hand sides and RK4 steps of the three plants (numba ``njit``).

Why compiled: a reference model evaluation is a dozen numpy calls on 2- or 3-element arrays,
about 50 us of interpreter and allocation overhead per RK4 stage, where the arithmetic is a few
hundred flops.  numba (a well-kept LLVM JIT) runs the same arithmetic on plain floats; the
functions are cached on disk (``cache=True``), so only the first import on a machine compiles.

The model terms here are the reference plants' own (rotpend_ros/core/plants): the grouped
constants are read from a reference plant object by :mod:`rotpend_ros.core.compiled.rig`, the mass
matrix M(q) and its derivatives dM/dq are the reference formulas term by term, and the velocity
forces follow from dM/dq by the same Lagrange identity as plants/lagrange.py.  test/test_fast.py
checks every derivative and step against the reference plants to 1e-12 on random states.

Parameter vector ``p`` (float64), laid out by :func:`rotpend_ros.core.compiled.rig.pack`:

====== ==================================================================================
index  meaning
====== ==================================================================================
0      voltage limit, V
1-4    actuator: torque = p1 * clip(p2 V + p3 arm_rate, -p4, p4) (N m)
5      Coulomb smoothing rate, rad/s
6-8    viscous friction per (relative) joint, N m s/rad
9-11   Coulomb friction per (relative) joint, N m
12-20  joint-rate map T (3 x 3, row major): relative rates = T qd, torques = T' f
21-    the plant's grouped constants (see :func:`mass_terms`)
====== ==================================================================================
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

FURUTA, PARALLEL, SERIAL = 0, 1, 2
#: index of the first plant constant in the parameter vector
PLANT = 21
N_PARAMS = 32


@njit(cache=True)
def n_dof(kind: int) -> int:
    """Joints of plant ``kind`` (2 for the Furuta pendulum, 3 for the double rigs)."""
    return 2 if kind == FURUTA else 3


@njit(cache=True)
def mass_terms(kind: int, p, q, m, dm, grav) -> None:  # pragma: no cover - compiled
    """M(q) into ``m``, dM/dq_k into ``dm[k]`` and dV/dq into ``grav`` (reference formulas)."""
    dm[:, :, :] = 0.0
    if kind == FURUTA:
        # furuta.py: c1, tilt_inertia, c2, c3, c4
        c1, tilt, c2, c3, c4 = p[PLANT], p[PLANT + 1], p[PLANT + 2], p[PLANT + 3], p[PLANT + 4]
        s, c = math.sin(q[1]), math.cos(q[1])
        m[0, 0] = c1 + tilt * s * s
        m[0, 1] = m[1, 0] = c2 * c
        m[1, 1] = c3
        # d/d alpha of M: what velocity_forces of furuta.py expands by hand.
        dm[1, 0, 0] = tilt * math.sin(2.0 * q[1])
        dm[1, 0, 1] = dm[1, 1, 0] = -c2 * s
        grav[0] = 0.0
        grav[1] = -c4 * s
    elif kind == PARALLEL:
        # double_parallel.py: disc_inertia, tilt_inertia[2], pendulum_inertia[2], coupling[2],
        # weight[2]
        m[0, 0] = p[PLANT]
        grav[0] = 0.0
        for j in (1, 2):
            b = q[j]
            s, c = math.sin(b), math.cos(b)
            tilt, coupling = p[PLANT + j], p[PLANT + 4 + j]
            m[0, 0] += tilt * (s * s)
            m[0, j] = m[j, 0] = coupling * c
            m[j, j] = p[PLANT + 2 + j]
            dm[j, 0, 0] = tilt * math.sin(2.0 * b)
            dm[j, 0, j] = dm[j, j, 0] = -coupling * s
            grav[j] = -p[PLANT + 6 + j] * s
        m[1, 2] = m[2, 1] = 0.0
    else:
        # double_serial.py: arm_inertia, k1..k5, g k6, g k7
        arm, k1, k2, k3 = p[PLANT], p[PLANT + 1], p[PLANT + 2], p[PLANT + 3]
        k4, k5, gk6, gk7 = p[PLANT + 4], p[PLANT + 5], p[PLANT + 6], p[PLANT + 7]
        s1, s2, c1, c2 = math.sin(q[1]), math.sin(q[2]), math.cos(q[1]), math.cos(q[2])
        s12 = math.sin(q[1] - q[2])
        m[0, 0] = arm + k2 * s1 * s1 + k5 * s2 * s2 + 2.0 * k4 * s1 * s2
        m[0, 1] = m[1, 0] = k1 * c1
        m[0, 2] = m[2, 0] = k3 * c2
        m[1, 1] = k2
        m[1, 2] = m[2, 1] = k4 * math.cos(q[1] - q[2])
        m[2, 2] = k5
        dm[1, 0, 0] = k2 * math.sin(2.0 * q[1]) + 2.0 * k4 * c1 * s2
        dm[1, 0, 1] = dm[1, 1, 0] = -k1 * s1
        dm[1, 1, 2] = dm[1, 2, 1] = -k4 * s12
        dm[2, 0, 0] = k5 * math.sin(2.0 * q[2]) + 2.0 * k4 * s1 * c2
        dm[2, 0, 2] = dm[2, 2, 0] = -k3 * s2
        dm[2, 1, 2] = dm[2, 2, 1] = k4 * s12
        grav[0] = 0.0
        grav[1] = -gk6 * s1
        grav[2] = -gk7 * s2


@njit(cache=True)
def bias_forces(kind: int, p, q, qd, m, dm, grav, h, friction: bool) -> None:  # pragma: no cover
    """h = c(q, qd) + dV/dq + f(qd) (N m) into ``h``; M(q) into ``m``.

    c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k (plants/lagrange.py); friction acts on
    the relative rates T qd and maps back by T' (plants/base.py, plants/double_serial.py).
    """
    n = n_dof(kind)
    mass_terms(kind, p, q, m, dm, grav)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            for k in range(n):
                acc += (dm[k, i, j] - 0.5 * dm[i, j, k]) * qd[j] * qd[k]
        h[i] = acc + grav[i]
    if friction:
        smoothing = p[5]
        for r in range(n):
            rate = 0.0
            for j in range(n):
                rate += p[12 + 3 * r + j] * qd[j]
            torque = p[6 + r] * rate + p[9 + r] * math.tanh(rate / smoothing)
            for j in range(n):
                h[j] += p[12 + 3 * r + j] * torque


@njit(cache=True)
def solve_spd(n: int, m, rhs, out) -> None:  # pragma: no cover - compiled
    """out = M^-1 rhs for a symmetric positive-definite 2x2 or 3x3 M.

    Closed form for 2x2 (as plants/base.solve_small); Gaussian elimination without pivoting for
    3x3, which is stable for a symmetric positive-definite matrix.
    """
    if n == 2:
        det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
        out[0] = (m[1, 1] * rhs[0] - m[0, 1] * rhs[1]) / det
        out[1] = (m[0, 0] * rhs[1] - m[1, 0] * rhs[0]) / det
        return
    a00, a01, a02 = m[0, 0], m[0, 1], m[0, 2]
    a11, a12, a22 = m[1, 1], m[1, 2], m[2, 2]
    b0, b1, b2 = rhs[0], rhs[1], rhs[2]
    l1, l2 = m[1, 0] / a00, m[2, 0] / a00
    a11, a12, b1 = a11 - l1 * a01, a12 - l1 * a02, b1 - l1 * b0
    a21, a22, b2 = m[2, 1] - l2 * a01, a22 - l2 * a02, b2 - l2 * b0
    l3 = a21 / a11
    a22, b2 = a22 - l3 * a12, b2 - l3 * b1
    out[2] = b2 / a22
    out[1] = (b1 - a12 * out[2]) / a11
    out[0] = (b0 - a01 * out[1] - a02 * out[2]) / a00


@njit(cache=True)
def arm_torque(p, volts: float, arm_rate: float) -> float:  # pragma: no cover - compiled
    """Rig.torque: the command clamped to the voltage limit, then the actuator (N m)."""
    v = min(max(volts, -p[0]), p[0])
    return p[1] * min(max(p[2] * v + p[3] * arm_rate, -p[4]), p[4])


@njit(cache=True)
def _derivative(kind, p, x, torque, friction, out, m, dm, grav, h, rhs):  # pragma: no cover
    n = n_dof(kind)
    q, qd = x[:n], x[n:2 * n]
    bias_forces(kind, p, q, qd, m, dm, grav, h, friction)
    for i in range(n):
        rhs[i] = -h[i]
        out[i] = qd[i]
    rhs[0] += torque
    solve_spd(n, m, rhs, out[n:2 * n])


@njit(cache=True)
def derivative(kind: int, p, x, torque: float, friction: bool = True):  # pragma: no cover
    """Plant.derivative: dx/dt for arm torque ``torque`` (N m)."""
    out = np.empty(x.shape[0])
    _derivative(kind, p, x, torque, friction, out, np.empty((3, 3)), np.empty((3, 3, 3)),
                np.empty(3), np.empty(3), np.empty(3))
    return out


@njit(cache=True)
def _integrate(kind, p, x, volts, dt, substeps, out, work, m, dm, grav, h,
               rhs):  # pragma: no cover - compiled
    n2 = x.shape[0]
    n = n2 // 2
    k1, k2, k3, k4, xt = work[0], work[1], work[2], work[3], work[4]
    hstep = dt / substeps
    out[:] = x
    for _ in range(substeps):
        _derivative(kind, p, out, arm_torque(p, volts, out[n]), True, k1, m, dm, grav, h, rhs)
        for i in range(n2):
            xt[i] = out[i] + 0.5 * hstep * k1[i]
        _derivative(kind, p, xt, arm_torque(p, volts, xt[n]), True, k2, m, dm, grav, h, rhs)
        for i in range(n2):
            xt[i] = out[i] + 0.5 * hstep * k2[i]
        _derivative(kind, p, xt, arm_torque(p, volts, xt[n]), True, k3, m, dm, grav, h, rhs)
        for i in range(n2):
            xt[i] = out[i] + hstep * k3[i]
        _derivative(kind, p, xt, arm_torque(p, volts, xt[n]), True, k4, m, dm, grav, h, rhs)
        for i in range(n2):
            out[i] = out[i] + (hstep / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def integrate(kind: int, p, x, volts: float, dt: float, substeps: int):  # pragma: no cover
    """Rig.step: state after ``dt`` s with ``volts`` held, ``substeps`` RK4 steps."""
    out = np.empty(x.shape[0])
    _integrate(kind, p, x, volts, dt, substeps, out, np.empty((5, x.shape[0])),
               np.empty((3, 3)), np.empty((3, 3, 3)), np.empty(3), np.empty(3), np.empty(3))
    return out


@njit(cache=True)
def integrate_batch(kind: int, params, states, volts, dt: float,
                    substeps: int) -> None:  # pragma: no cover - compiled
    """Every draw ``i`` of ``states`` (N x 2n) advanced in place by :func:`integrate` with its
    own parameters ``params[i]`` and command ``volts[i]``; scratch allocated once per call."""
    n2 = states.shape[1]
    out = np.empty(n2)
    work = np.empty((5, n2))
    m, dm = np.empty((3, 3)), np.empty((3, 3, 3))
    grav, h, rhs = np.empty(3), np.empty(3), np.empty(3)
    for i in range(states.shape[0]):
        _integrate(kind, params[i], states[i], volts[i], dt, substeps, out, work, m, dm, grav,
                   h, rhs)
        states[i, :] = out


@njit(cache=True)
def rollout(kind: int, p, x0, volts, dt: float, substeps: int):  # pragma: no cover - compiled
    """States (len(volts) x 2n) of :func:`integrate` applied sample after sample from
    ``x0`` with ``volts[k]`` held over sample ``k``: row k is the state at the start of sample
    k (row 0 is ``x0``). One call per trajectory: a fit simulating thousands of samples per
    residual spent most of its time crossing into a per-sample kernel."""
    n2 = x0.shape[0]
    states = np.empty((volts.shape[0], n2))
    x, out = x0.copy(), np.empty(n2)
    work = np.empty((5, n2))
    m, dm = np.empty((3, 3)), np.empty((3, 3, 3))
    grav, h, rhs = np.empty(3), np.empty(3), np.empty(3)
    for k in range(volts.shape[0]):
        states[k, :] = x
        _integrate(kind, p, x, volts[k], dt, substeps, out, work, m, dm, grav, h, rhs)
        x[:] = out
    return states


@njit(cache=True)
def torque_for_arm_acceleration(kind: int, p, x, arm_acceleration: float
                                ) -> float:  # pragma: no cover - compiled
    """swing_up.arm_torque_for_acceleration: arm torque (N m) giving ``arm_acceleration``.

    Rows 1.. of M qdd = S tau - h give M_uu qdd_u = -M_u0 a - h_u; row 0 gives tau.
    """
    n = n_dof(kind)
    m, dm = np.empty((3, 3)), np.empty((3, 3, 3))
    grav, h = np.empty(3), np.empty(3)
    bias_forces(kind, p, x[:n], x[n:2 * n], m, dm, grav, h, True)
    sub = np.empty((3, 3))
    rhs = np.empty(3)
    unact = np.empty(3)
    for i in range(1, n):
        rhs[i - 1] = -m[i, 0] * arm_acceleration - h[i]
        for j in range(1, n):
            sub[i - 1, j - 1] = m[i, j]
    if n == 2:
        unact[0] = rhs[0] / sub[0, 0]
    else:
        solve_spd(2, sub, rhs, unact)
    torque = m[0, 0] * arm_acceleration + h[0]
    for j in range(1, n):
        torque += m[0, j] * unact[j - 1]
    return torque


@njit(cache=True)
def pendulum_energy(kind: int, p, x, index: int):  # pragma: no cover - compiled
    """(energy, input gain) of pendulum ``index``: the plant's ``pendulum_energy`` (J, arm
    held, zero upright at rest) and ``energy_input_gain`` (its rate per unit arm acceleration,
    kg m^2 rad/s; the double rigs'), from the same mass matrix as :func:`mass_terms`.

    Serial: ``index`` 1 is both rods together, 2 the outer rod alone (double_serial.py).
    """
    n = n_dof(kind)
    m, dm, grav = np.empty((3, 3)), np.empty((3, 3, 3)), np.empty(3)
    mass_terms(kind, p, x[:n], m, dm, grav)
    if kind == FURUTA:
        rate = x[3]
        return (0.5 * p[PLANT + 3] * rate * rate + p[PLANT + 4] * (math.cos(x[1]) - 1.0),
                -m[0, 1] * rate)
    if kind == PARALLEL:
        rate = x[3 + index]
        return (0.5 * p[PLANT + 2 + index] * rate * rate
                + p[PLANT + 6 + index] * (math.cos(x[index]) - 1.0), -m[0, index] * rate)
    gk6, gk7 = p[PLANT + 6], p[PLANT + 7]
    r1, r2 = x[4], x[5]
    if index == 1:
        kinetic = 0.5 * (m[1, 1] * r1 * r1 + 2.0 * m[1, 2] * r1 * r2 + m[2, 2] * r2 * r2)
        return (kinetic + gk6 * (math.cos(x[1]) - 1.0) + gk7 * (math.cos(x[2]) - 1.0),
                -(m[0, 1] * r1 + m[0, 2] * r2))
    return (0.5 * p[PLANT + 5] * r2 * r2 + gk7 * (math.cos(x[2]) - 1.0), -m[0, 2] * r2)


def warm_up() -> None:
    """Compile (first use on a machine) or load from numba's cache every kernel, for all
    plants: call before timing anything, so no measured sample pays for it."""
    p = np.zeros(N_PARAMS)
    p[0] = p[1] = p[2] = p[4] = p[5] = 1.0
    p[12:21] = np.eye(3).ravel()
    # Plant constants that make M positive definite for each layout.
    constants = {FURUTA: [3.0, 1.0, 1.0, 3.0, 1.0],
                 PARALLEL: [3.0, 1.0, 1.0, 3.0, 3.0, 1.0, 1.0, 1.0, 1.0],
                 SERIAL: [3.0, 1.0, 2.0, 1.0, 0.5, 2.0, 1.0, 1.0]}
    for kind in (FURUTA, PARALLEL, SERIAL):
        p[PLANT:PLANT + len(constants[kind])] = constants[kind]
        x = np.zeros(2 * n_dof(kind))
        derivative(kind, p, x, 0.0, True)
        integrate(kind, p, x, 0.0, 1e-3, 1)
        integrate_batch(kind, p[None, :], x[None, :].copy(), np.zeros(1), 1e-3, 1)
        rollout(kind, p, x, np.zeros(2), 1e-3, 1)
        torque_for_arm_acceleration(kind, p, x, 0.0)
        pendulum_energy(kind, p, x, 1)
