"""Planned swing-ups: direct collocation of a rig model, and time-varying LQR along the plan.

Shared by the serial double pendulum (arm-acceleration input, :mod:`double_serial_swing_up`) and
the Furuta rig (volts input, :mod:`planned_swing_up`).  A model is a function
``dynamics(x, u) -> dx/dt``; the plan is trapezoidal direct collocation solved by scipy's
trust-constr SQP with the sparse constraint Jacobian (Graichen et al., Automatica 2007, plan
the swing-up of a double pendulum on a cart the same way); the tracking gains are a backward
Riccati recursion on the ZOH linearisation along the plan, augmented with the previous command
because every command acts one sample late (the balance design's timing).

Plans and gains take seconds to compute, so they are cached per parameter set on disk
(``ROTPEND_CACHE_DIR``, default ``~/.cache/rotpend_ros``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy import sparse
from scipy.interpolate import CubicHermiteSpline
from scipy.linalg import solve_discrete_are
from scipy.optimize import Bounds, NonlinearConstraint, SR1, minimize

from rotpend_ros.core.control.lqr import delay_augmented, discretise
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.wrapping import wrap_angle

#: dx/dt of a model for state x (contract order) and input u
Dynamics = Callable[[Array, float], Array]


@dataclass(frozen=True)
class SwingUpTrajectory:
    """A planned swing-up: collocation nodes of a model.

    Attributes
    ----------
    t : (N+1,) array, s
    x : (N+1, n) array, state in contract order (rad, rad/s)
    u : (N+1,) array, the model's input (linear between nodes)
    defect : float
        Largest collocation defect of the solution (rad or rad/s).
    """

    t: Array
    x: Array
    u: Array
    defect: float

    @property
    def duration(self) -> float:
        """Planned time, s."""
        return float(self.t[-1])

    def sample(self, dynamics: Dynamics, dt: float) -> tuple[Array, Array]:
        """Reference states at t_k = k dt and the ZOH input over [t_k, t_k+1].

        States are cubic Hermite interpolants through the nodes with the model's derivatives;
        the input is the planned profile at each interval's midpoint.
        """
        derivs = np.array([dynamics(x, u) for x, u in zip(self.x, self.u)])
        steps = int(round(self.duration / dt))
        t = np.arange(steps + 1) * dt
        x_ref = CubicHermiteSpline(self.t, self.x, derivs)(np.minimum(t, self.duration))
        u_ref = np.interp(t + 0.5 * dt, self.t, self.u)
        return x_ref, u_ref


def model_jacobians(dynamics: Dynamics, x: Array, u: float, step: float = 1e-6
                    ) -> tuple[Array, Array]:
    """d f / d x and d f / d u of ``dynamics`` at (x, u) (central differences)."""
    n = len(x)
    a = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        a[:, i] = (dynamics(x + e, u) - dynamics(x - e, u)) / (2 * step)
    b = (dynamics(x, u + step) - dynamics(x, u - step)) / (2 * step)
    return a, b


class Collocation:
    """Minimum-effort trapezoidal collocation from ``start`` to ``end`` in ``duration``:
    z = [x_0..x_N, u_0..u_N], optionally with ``|u|`` <= ``input_limit``."""

    def __init__(self, dynamics: Dynamics, start: Array, end: Array, duration: float,
                 intervals: int, input_limit: float | None = None) -> None:
        self.dynamics = dynamics
        self.start, self.end = np.asarray(start, float), np.asarray(end, float)
        self.n_state = len(self.start)
        self.n = intervals
        self.h = duration / intervals
        self.input_limit = input_limit
        self.weights = np.full(intervals + 1, self.h)
        self.weights[[0, -1]] *= 0.5
        self.n_x = self.n_state * (intervals + 1)

    def unpack(self, z: Array) -> tuple[Array, Array]:
        return z[:self.n_x].reshape(self.n + 1, self.n_state), z[self.n_x:]

    def effort(self, z: Array) -> float:
        u = self.unpack(z)[1]
        return float(self.weights @ u ** 2)

    def effort_gradient(self, z: Array) -> Array:
        g = np.zeros_like(z)
        g[self.n_x:] = 2.0 * self.weights * self.unpack(z)[1]
        return g

    def effort_hessian(self, z: Array) -> sparse.spmatrix:
        return sparse.diags(np.concatenate([np.zeros(self.n_x), 2.0 * self.weights]))

    def constraints(self, z: Array) -> Array:
        """Defects x_k+1 - x_k - h/2 (f_k + f_k+1), then both boundary conditions."""
        x, u = self.unpack(z)
        f = np.array([self.dynamics(xk, uk) for xk, uk in zip(x, u)])
        defects = x[1:] - x[:-1] - 0.5 * self.h * (f[:-1] + f[1:])
        return np.concatenate([defects.ravel(), x[0] - self.start, x[-1] - self.end])

    def constraint_jacobian(self, z: Array) -> sparse.csr_matrix:
        """Block-sparse Jacobian of :meth:`constraints` (assembled as COO triplets)."""
        x, u = self.unpack(z)
        blocks = [model_jacobians(self.dynamics, xk, uk) for xk, uk in zip(x, u)]
        ns = self.n_state
        half, eye = 0.5 * self.h, np.eye(ns)
        rows, cols, vals = [], [], []

        def put(r0: int, c0: int, block: Array) -> None:
            r, c = np.indices(block.shape)
            rows.append((r + r0).ravel())
            cols.append((c + c0).ravel())
            vals.append(block.ravel())

        for k in range(self.n):
            (a0, b0), (a1, b1) = blocks[k], blocks[k + 1]
            r0 = ns * k
            put(r0, ns * k, -eye - half * a0)
            put(r0, ns * (k + 1), eye - half * a1)
            put(r0, self.n_x + k, (-half * b0)[:, None])
            put(r0, self.n_x + k + 1, (-half * b1)[:, None])
        put(ns * self.n, 0, eye)
        put(ns * (self.n + 1), self.n_x - ns, eye)
        shape = (ns * (self.n + 2), z.size)
        return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))), shape=shape)

    def initial_guess(self) -> Array:
        """Every joint turning uniformly from its start to its end position, no input."""
        s = np.linspace(0.0, 1.0, self.n + 1)[:, None]
        dof = self.n_state // 2
        x = np.zeros((self.n + 1, self.n_state))
        x[:, :dof] = self.start[:dof] + s * (self.end[:dof] - self.start[:dof])
        x[:, dof:] = (self.end[:dof] - self.start[:dof]) / (self.n * self.h)
        return np.concatenate([x.ravel(), np.zeros(self.n + 1)])

    def solve(self, maxiter: int = 400) -> SwingUpTrajectory:
        """The minimum-effort plan.

        Raises
        ------
        RuntimeError
            The solver found no trajectory meeting the dynamics (try a longer duration or a
            higher input limit).
        """
        con = NonlinearConstraint(self.constraints, 0.0, 0.0, jac=self.constraint_jacobian,
                                  hess=SR1())
        bounds = None
        if self.input_limit is not None:
            low = np.full(self.n_x + self.n + 1, -np.inf)
            low[self.n_x:] = -self.input_limit
            bounds = Bounds(low, -low)
        with warnings.catch_warnings():
            # SR1 skips an update when a step does not change the gradient; harmless here.
            warnings.filterwarnings('ignore', message='delta_grad == 0.0', category=UserWarning)
            result = minimize(self.effort, self.initial_guess(), jac=self.effort_gradient,
                              hess=self.effort_hessian, constraints=[con], bounds=bounds,
                              method='trust-constr', options={'maxiter': maxiter,
                                                              'xtol': 1e-10})
        defect = float(np.abs(self.constraints(result.x)).max())
        if defect > 1e-6:
            raise RuntimeError(f'swing-up planning failed (defect {defect:.3g}): '
                               f'{result.message}')
        x, u = self.unpack(result.x)
        return SwingUpTrajectory(np.linspace(0.0, self.n * self.h, self.n + 1), x, u, defect)

    def check(self, t: Array, x: Array, u: Array) -> SwingUpTrajectory | None:
        """A plan read back (from the disk cache) if it still meets this problem."""
        if x.shape != (self.n + 1, self.n_state) or u.shape != (self.n + 1,):
            return None
        defect = float(np.abs(self.constraints(np.concatenate([x.ravel(), u]))).max())
        return SwingUpTrajectory(t, x, u, defect) if defect < 1e-6 else None


def rig_key(rig: Rig) -> tuple:
    """Every number the rig's volts-input model depends on (a cache key's rig part)."""
    return (type(rig.plant).__name__, dataclasses.astuple(rig.plant.params),
            type(rig.actuator).__name__, dataclasses.astuple(rig.actuator.params),
            rig.voltage_limit)


def cache_file(name: str, key: tuple) -> Path:
    """Where the artefact ``name`` for ``key`` (every number it depends on) is cached."""
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:20]
    root = Path(os.environ.get('ROTPEND_CACHE_DIR', Path.home() / '.cache' / 'rotpend_ros'))
    return root / f'{name}_{digest}.npz'


def load_arrays(path: Path, *names: str) -> tuple[Array, ...] | None:
    """The named arrays of a cached file, or None (absent, unreadable, or lacking one)."""
    try:
        with np.load(path) as data:
            return tuple(data[n] for n in names)
    except (OSError, KeyError, ValueError):
        return None


def store_arrays(path: Path, **arrays: Array) -> None:
    """Write ``arrays`` atomically; a read-only cache directory only costs a recomputation."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f'.{os.getpid()}.tmp.npz')
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass


def cached_plan(problem: Collocation, path: Path) -> SwingUpTrajectory:
    """The plan of ``problem``: from ``path`` if it is there and still meets the problem,
    else solved and stored there."""
    arrays = load_arrays(path, 't', 'x', 'u')
    plan = problem.check(*arrays) if arrays is not None else None
    if plan is None:
        plan = problem.solve()
        store_arrays(path, t=plan.t, x=plan.x, u=plan.u)
    return plan


class TimeVaryingLqr:
    """Discrete delay-compensated LQR gains along a reference, ending in the LQR about the
    upright rest (state 0, input 0) of the same model.

    Gains act on [x - x_ref_k, u_(k-1) - u_ref_(k-1)]; ``gains[k]`` is for sample k.
    """

    def __init__(self, dynamics: Dynamics, x_ref: Array, u_ref: Array, dt: float,
                 q_weights: Array, r_weight: float) -> None:
        n = x_ref.shape[1]
        q = np.diag(np.concatenate([np.asarray(q_weights, dtype=float), [0.0]]))
        r = np.array([[r_weight]])
        a, b = delay_augmented(*discretise(*model_jacobians(dynamics, np.zeros(n), 0.0), dt))
        p = solve_discrete_are(a, b, q, r)
        #: gain of the final upright regulator, (n + 1,)
        self.final_gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]
        steps = len(x_ref) - 1
        self.gains = np.zeros((steps, n + 1))
        for k in range(steps - 1, -1, -1):
            a, b = delay_augmented(*discretise(*model_jacobians(dynamics, x_ref[k], u_ref[k]),
                                               dt))
            gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
            p = q + a.T @ p @ (a - b @ gain)
            p = 0.5 * (p + p.T)
            self.gains[k] = gain[0]

    @classmethod
    def from_gains(cls, gains: Array, final_gain: Array) -> 'TimeVaryingLqr':
        """Gains computed before (a disk cache)."""
        lqr = cls.__new__(cls)
        lqr.gains, lqr.final_gain = gains, final_gain
        return lqr


def cached_tracking(path: Path, steps: int, n_state: int,
                    design: Callable[[], TimeVaryingLqr]) -> TimeVaryingLqr:
    """Tracking gains from ``path`` if they have the expected shape, else ``design()``,
    stored there (a Riccati step per sample, about 1 ms each)."""
    arrays = load_arrays(path, 'gains', 'final_gain')
    if arrays is not None and arrays[0].shape == (steps, n_state + 1) and \
            arrays[1].shape == (n_state + 1,):
        return TimeVaryingLqr.from_gains(*arrays)
    lqr = design()
    store_arrays(path, gains=lqr.gains, final_gain=lqr.final_gain)
    return lqr


def at_hanging_rest(x: Array, n_dof: int, rest_deg: float, rest_rate: float) -> bool:
    """Every pendulum within ``rest_deg`` of hanging and every rate below ``rest_rate``
    (rad/s): where a plan from hanging rest may start."""
    near = np.all(np.abs(wrap_angle(x[1:n_dof] - math.pi)) < math.radians(rest_deg))
    return bool(near and np.all(np.abs(x[n_dof:]) < rest_rate))


@dataclass(frozen=True)
class TrackingSample:
    """One sample of tracking a plan with :class:`TimeVaryingLqr`'s gains.

    Attributes
    ----------
    error : (n,) array
        State minus reference (pendulum angles wrapped), rad and rad/s.
    gain : (n + 1,) array
        The sample's gain on [error, previous command - previous reference input].
    u_ff, u_prev_ref : float
        Planned input over the coming interval, and over the current one.
    """

    error: Array
    gain: Array
    u_ff: float
    u_prev_ref: float

    def command(self, previous: float) -> float:
        """The input: feed-forward less the gain on the error and the last command's."""
        return self.u_ff - float(self.gain @ np.concatenate([self.error,
                                                             [previous - self.u_prev_ref]]))


def tracking_sample(lqr: TimeVaryingLqr, x_ref: Array, u_ref: Array, step: int,
                    arm_offset: float, x: Array) -> TrackingSample:
    """Sample ``step`` of the plan (``x_ref``, ``u_ref`` from :meth:`SwingUpTrajectory.sample`)
    at state ``x``, the plan shifted to start at arm angle ``arm_offset``; past its end, the
    final gain about upright rest."""
    n_dof = x_ref.shape[1] // 2
    if step < len(lqr.gains):
        gain, ref = lqr.gains[step], x_ref[step].copy()
        u_ff, u_prev_ref = float(u_ref[step + 1]), float(u_ref[step])
    else:
        gain, ref, u_ff, u_prev_ref = lqr.final_gain, np.zeros(2 * n_dof), 0.0, 0.0
    ref[0] += arm_offset
    error = np.asarray(x, dtype=float) - ref
    error[1:n_dof] = wrap_angle(error[1:n_dof])
    return TrackingSample(error, gain, u_ff, u_prev_ref)
