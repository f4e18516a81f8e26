"""Swing-up of the serial double pendulum: a planned trajectory tracked by time-varying LQR.

Energy pumping alone brings a double pendulum to the upright energy but not to the upright
*state*: the rods wander chaotically on that energy level and pass the small catch region of the
balance LQR only by chance.  So, as in Graichen et al. (Automatica 2007) for the double pendulum
on a cart, the swing-up is planned:

1. :func:`plan_swing_up` solves for a minimum-effort arm-acceleration profile u(t) that takes
   the paper's acceleration-input model (paper 002, F = [u 0 0]) from hanging rest to upright
   rest in ``duration`` seconds: trapezoidal direct collocation, solved by scipy's trust-constr
   SQP with the sparse constraint Jacobian;
2. :class:`TimeVaryingLqr` computes discrete LQR gains along the trajectory (backward Riccati
   recursion on the ZOH linearisation, augmented with the previous command like the balance
   design, because every command acts one sample late), ending in the upright LQR;
3. :class:`TrajectorySwingUp` tracks it: the arm-acceleration command u_ff - K (x - x_ref) is
   realised as a motor torque through collocated partial feedback linearisation on the full
   model, and the supervisor's LQR takes over in the catch region.  From any state other than
   hanging rest it first removes energy (energy shaping toward hanging rest), and it returns to
   that if the tracking error grows beyond ``abort_deg``.

The plan is the only expensive step (about 11 s for the default 40 intervals on these machines):
it is made on the first tracking sample, not at construction, and cached per parameter set in
memory and on disk (``ROTPEND_CACHE_DIR``, default ``~/.cache/rotpend_ros``).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.interpolate import CubicHermiteSpline
from scipy.linalg import solve_discrete_are
from scipy.optimize import NonlinearConstraint, SR1, minimize

from rotpend_ros.core.control.double_swing_up import (EnergyShapingSwingUp, EnergyTerm,
                                                      hanging_energy)
from rotpend_ros.core.control.lqr import delay_augmented, discretise
from rotpend_ros.core.control.swing_up import (SwingUpLaw, arm_acceleration_gains,
                                               arm_torque_for_acceleration)
from rotpend_ros.core.measure.encoder import rest_positions
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.plants.double_serial import DoubleSerialParams, DoubleSerialPlant
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec
from rotpend_ros.core.wrapping import wrap_angle

N_STATE = 6
HANGING = np.concatenate([rest_positions(3), np.zeros(3)])


@dataclass(frozen=True)
class SerialSwingParams(arm_acceleration_gains(2000.0, 10.0, 2.0, 2.0,
                                               'per unit of the shaping signal',
                                               'rad/s^2 per J kg m^2 rad/s',
                                               context='energy removal: ', prefix='settle_')):
    """Serial double pendulum swing-up: planned trajectory + time-varying LQR."""

    duration: float = field(default=2.0, metadata=spec(
        'planned swing-up time, hanging rest to upright rest', 's', 0.5, 10.0))
    intervals: int = field(default=40, metadata=spec(
        'collocation intervals of the plan', '', 10, 400))
    track_q_weights: tuple[float, ...] = field(default=(10.0, 100.0, 100.0, 1.0, 1.0, 1.0),
                                               metadata=spec(
        'tracking LQR state weights (acceleration-input model)', '', 0.0, 1e9, length=6))
    track_r_weight: float = field(default=1.0, metadata=spec(
        'tracking LQR weight on the arm acceleration', '1/(rad/s^2)^2', 1e-9, 1e9))
    abort_deg: float = field(default=45.0, metadata=spec(
        'tracking error (any rod) beyond which the attempt is abandoned and the rods are '
        'brought back to hanging rest', 'deg', 1.0, 360.0, read_only=False))
    rest_deg: float = field(default=3.0, metadata=spec(
        'rods within this of hanging (and slower than rest_rate) count as at rest', 'deg',
        0.1, 90.0, read_only=False))
    rest_rate: float = field(default=0.3, metadata=spec(
        'rate below which the rods count as at rest', 'rad/s', 0.0, 100.0, read_only=False))


@dataclass(frozen=True)
class SwingUpTrajectory:
    """A planned swing-up: collocation nodes of the acceleration-input model.

    Attributes
    ----------
    t : (N+1,) array, s
    x : (N+1, 6) array, state in contract order (rad, rad/s)
    u : (N+1,) array, arm acceleration, rad/s^2 (linear between nodes)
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

    def sample(self, plant: DoubleSerialPlant, dt: float) -> tuple[Array, Array]:
        """Reference states at t_k = k dt and the ZOH input over [t_k, t_k+1].

        States are cubic Hermite interpolants through the nodes with the model's derivatives;
        the input is the planned profile at each interval's midpoint.
        """
        derivs = np.array([plant.acceleration_input_derivative(x, u)
                           for x, u in zip(self.x, self.u)])
        steps = int(round(self.duration / dt))
        t = np.arange(steps + 1) * dt
        x_ref = CubicHermiteSpline(self.t, self.x, derivs)(np.minimum(t, self.duration))
        u_ref = np.interp(t + 0.5 * dt, self.t, self.u)
        return x_ref, u_ref


def model_jacobians(plant: DoubleSerialPlant, x: Array, u: float, step: float = 1e-6
                    ) -> tuple[Array, Array]:
    """d f / d x and d f / d u of the acceleration-input model (central differences)."""
    a = np.zeros((N_STATE, N_STATE))
    for i in range(N_STATE):
        e = np.zeros(N_STATE)
        e[i] = step
        a[:, i] = (plant.acceleration_input_derivative(x + e, u)
                   - plant.acceleration_input_derivative(x - e, u)) / (2 * step)
    b = (plant.acceleration_input_derivative(x, u + step)
         - plant.acceleration_input_derivative(x, u - step)) / (2 * step)
    return a, b


class _Collocation:
    """Trapezoidal collocation of the acceleration-input model: z = [x_0..x_N, u_0..u_N]."""

    def __init__(self, plant: DoubleSerialPlant, duration: float, intervals: int) -> None:
        self.plant = plant
        self.n = intervals
        self.h = duration / intervals
        self.weights = np.full(intervals + 1, self.h)
        self.weights[[0, -1]] *= 0.5
        self.n_x = N_STATE * (intervals + 1)

    def unpack(self, z: Array) -> tuple[Array, Array]:
        return z[:self.n_x].reshape(self.n + 1, N_STATE), z[self.n_x:]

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
        f = np.array([self.plant.acceleration_input_derivative(xk, uk) for xk, uk in zip(x, u)])
        defects = x[1:] - x[:-1] - 0.5 * self.h * (f[:-1] + f[1:])
        return np.concatenate([defects.ravel(), x[0] - HANGING, x[-1]])

    def constraint_jacobian(self, z: Array) -> sparse.csr_matrix:
        """Block-sparse Jacobian of :meth:`constraints` (assembled as COO triplets)."""
        x, u = self.unpack(z)
        blocks = [model_jacobians(self.plant, xk, uk) for xk, uk in zip(x, u)]
        half, eye = 0.5 * self.h, np.eye(N_STATE)
        rows, cols, vals = [], [], []

        def put(r0: int, c0: int, block: Array) -> None:
            r, c = np.indices(block.shape)
            rows.append((r + r0).ravel())
            cols.append((c + c0).ravel())
            vals.append(block.ravel())

        for k in range(self.n):
            (a0, b0), (a1, b1) = blocks[k], blocks[k + 1]
            r0 = N_STATE * k
            put(r0, N_STATE * k, -eye - half * a0)
            put(r0, N_STATE * (k + 1), eye - half * a1)
            put(r0, self.n_x + k, (-half * b0)[:, None])
            put(r0, self.n_x + k + 1, (-half * b1)[:, None])
        put(N_STATE * self.n, 0, eye)
        put(N_STATE * (self.n + 1), self.n_x - N_STATE, eye)
        shape = (N_STATE * (self.n + 2), z.size)
        return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))), shape=shape)

    def initial_guess(self) -> Array:
        """Both rods turning uniformly from hanging to upright, arm still."""
        s = np.linspace(0.0, 1.0, self.n + 1)
        x = np.zeros((self.n + 1, N_STATE))
        x[:, 1] = x[:, 2] = math.pi * (1.0 - s)
        x[:, 4] = x[:, 5] = -math.pi / (self.n * self.h)
        return np.concatenate([x.ravel(), np.zeros(self.n + 1)])


#: bump when the planning problem changes, so stale disk-cached plans are not reused
PLAN_VERSION = 1


def cache_path(params: DoubleSerialParams, duration: float, intervals: int,
               tracking: tuple = ()) -> Path:
    """Where the plan for these parameters (or, with ``tracking`` = (dt, q weights, r weight),
    its tracking gains) is cached on disk."""
    key = (PLAN_VERSION, dataclasses.astuple(params), duration, intervals)
    name = 'serial_swing_up'
    if tracking:
        key, name = key + tuple(tracking), 'serial_tracking'
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:20]
    root = Path(os.environ.get('ROTPEND_CACHE_DIR', Path.home() / '.cache' / 'rotpend_ros'))
    return root / f'{name}_{digest}.npz'


def _load_cached(path: Path, problem: '_Collocation') -> SwingUpTrajectory | None:
    """A cached plan, if present and still meeting the model (guards against a stale file)."""
    try:
        with np.load(path) as data:
            t, x, u = data['t'], data['x'], data['u']
    except (OSError, KeyError, ValueError):
        return None
    if x.shape != (problem.n + 1, N_STATE) or u.shape != (problem.n + 1,):
        return None
    defect = float(np.abs(problem.constraints(np.concatenate([x.ravel(), u]))).max())
    return SwingUpTrajectory(t, x, u, defect) if defect < 1e-6 else None


def _store(path: Path, **arrays: Array) -> None:
    """Write ``arrays`` atomically; a read-only cache directory only costs a recomputation."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f'.{os.getpid()}.tmp.npz')
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass


@functools.lru_cache(maxsize=8)
def plan_swing_up(params: DoubleSerialParams, duration: float, intervals: int
                  ) -> SwingUpTrajectory:
    """Minimum-effort swing-up of the acceleration-input model.

    Cached per parameter set in memory and on disk (see :func:`cache_path`).

    Raises
    ------
    RuntimeError
        The solver found no trajectory meeting the dynamics (try a longer duration).
    """
    problem = _Collocation(DoubleSerialPlant(params), duration, intervals)
    path = cache_path(params, duration, intervals)
    cached = _load_cached(path, problem)
    if cached is not None:
        return cached
    con = NonlinearConstraint(problem.constraints, 0.0, 0.0,
                              jac=problem.constraint_jacobian, hess=SR1())
    with warnings.catch_warnings():
        # SR1 skips an update when a step does not change the gradient; harmless here.
        warnings.filterwarnings('ignore', message='delta_grad == 0.0', category=UserWarning)
        result = minimize(problem.effort, problem.initial_guess(), jac=problem.effort_gradient,
                          hess=problem.effort_hessian, constraints=[con],
                          method='trust-constr', options={'maxiter': 400, 'xtol': 1e-10})
    defect = float(np.abs(problem.constraints(result.x)).max())
    if defect > 1e-6:
        raise RuntimeError(f'swing-up planning failed (defect {defect:.3g}): {result.message}')
    x, u = problem.unpack(result.x)
    plan = SwingUpTrajectory(np.linspace(0.0, duration, intervals + 1), x, u, defect)
    _store(path, t=plan.t, x=plan.x, u=plan.u)
    return plan


class TimeVaryingLqr:
    """Discrete delay-compensated LQR gains along a reference, ending in the upright LQR."""

    def __init__(self, plant: DoubleSerialPlant, x_ref: Array, u_ref: Array, dt: float,
                 q_weights: Array, r_weight: float) -> None:
        q = np.diag(np.concatenate([np.asarray(q_weights, dtype=float), [0.0]]))
        r = np.array([[r_weight]])
        a, b = delay_augmented(*discretise(*model_jacobians(plant, np.zeros(N_STATE), 0.0),
                                           dt))
        p = solve_discrete_are(a, b, q, r)
        #: gain of the final upright regulator, (7,)
        self.final_gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]
        steps = len(x_ref) - 1
        self.gains = np.zeros((steps, N_STATE + 1))
        gain = self.final_gain
        for k in range(steps - 1, -1, -1):
            a, b = delay_augmented(*discretise(*model_jacobians(plant, x_ref[k], u_ref[k]),
                                               dt))
            gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
            p = q + a.T @ p @ (a - b @ gain)
            p = 0.5 * (p + p.T)
            self.gains[k] = gain[0]

    @classmethod
    def from_gains(cls, gains: Array, final_gain: Array) -> 'TimeVaryingLqr':
        """Gains computed before (the disk cache of :func:`tracking_lqr`)."""
        lqr = cls.__new__(cls)
        lqr.gains, lqr.final_gain = gains, final_gain
        return lqr


@functools.lru_cache(maxsize=8)
def tracking_lqr(params: DoubleSerialParams, duration: float, intervals: int, dt: float,
                 q_weights: tuple[float, ...], r_weight: float) -> TimeVaryingLqr:
    """:class:`TimeVaryingLqr` along the plan of these parameters, sampled every ``dt`` s.

    Like the plan, a design artefact of the nominal parameters (a Riccati step per sample,
    about 1 ms each: 2 s at 1 kHz), so cached in memory and on disk (see :func:`cache_path`).
    """
    path = cache_path(params, duration, intervals, (dt, tuple(q_weights), r_weight))
    steps = int(round(duration / dt))
    try:
        with np.load(path) as data:
            gains, final_gain = data['gains'], data['final_gain']
        if gains.shape == (steps, N_STATE + 1) and final_gain.shape == (N_STATE + 1,):
            return TimeVaryingLqr.from_gains(gains, final_gain)
    except (OSError, KeyError, ValueError):
        pass
    plant = DoubleSerialPlant(params)
    x_ref, u_ref = plan_swing_up(params, duration, intervals).sample(plant, dt)
    lqr = TimeVaryingLqr(plant, x_ref, u_ref, dt, q_weights, r_weight)
    _store(path, gains=lqr.gains, final_gain=lqr.final_gain)
    return lqr


class TrajectorySwingUp(SwingUpLaw):
    """Settle to hanging rest, then track the planned swing-up (see module docstring)."""

    def __init__(self, rig: Rig, p: SerialSwingParams) -> None:
        if not isinstance(rig.plant, DoubleSerialPlant):
            raise TypeError('TrajectorySwingUp needs the serial double pendulum')
        self.rig, self.params = rig, p
        self.dt: float | None = None
        self.lqr: TimeVaryingLqr | None = None
        self.settle_law = EnergyShapingSwingUp(
            rig, (EnergyTerm(1, hanging_energy(rig, 1)),), p.settle_accel_gain,
            p.settle_accel_limit, p.arm_kp, p.arm_kd)
        self.reset()

    def prepare(self, dt: float) -> None:
        """Set the control sample period (s); the plan itself is made when first needed."""
        if self.dt != dt:
            self.dt = dt
            self.lqr = None

    def plan(self) -> None:
        """Plan the swing-up and its tracking gains now (otherwise done lazily).

        Lazily, because planning takes seconds: a controller that only balances (started
        inside the catch region) never pays for it, and one that swings up pays once, at the
        first tracking sample, while the rods hang at rest.
        """
        if self.dt is None:
            raise RuntimeError('TrajectorySwingUp.prepare(dt) was not called')
        if self.lqr is not None:
            return
        plant, p = self.rig.plant, self.params
        self.trajectory = plan_swing_up(plant.params, p.duration, p.intervals)
        self.x_ref, self.u_ref = self.trajectory.sample(plant, self.dt)
        self.lqr = tracking_lqr(plant.params, p.duration, p.intervals, self.dt,
                                tuple(p.track_q_weights), p.track_r_weight)

    def reset(self) -> None:
        """Start over: settle (if needed), then track from the first sample."""
        self.phase = 'settle'
        self.step = 0
        self.arm_offset = 0.0
        self.previous = 0.0
        self.attempts = 0

    def at_hanging_rest(self, x: Array) -> bool:
        """Rods within rest_deg of hanging and every rate below rest_rate."""
        p = self.params
        near = np.all(np.abs(wrap_angle(x[1:3] - math.pi)) < math.radians(p.rest_deg))
        return bool(near and np.all(np.abs(x[3:]) < p.rest_rate))

    def settling(self, x: Array) -> bool:
        """The settle phase for this sample: True (the settle law's command in ``previous``)
        until the rods hang at rest; then plan and start tracking (False)."""
        if self.phase != 'settle':
            return False
        if not self.at_hanging_rest(x):
            self.previous = self.settle_law.desired_arm_acceleration(x)
            return True
        # The plan is invariant to the arm angle: start it wherever the arm is.
        self.plan()
        self.phase, self.step, self.arm_offset = 'track', 0, float(x[0])
        self.attempts += 1
        return False

    def desired_arm_acceleration(self, x: Array) -> float:
        """Arm acceleration command, rad/s^2, advancing the phase machine one sample."""
        if self.settling(x):
            return self.previous
        k = min(self.step, len(self.lqr.gains))
        if k < len(self.lqr.gains):
            gain, x_ref = self.lqr.gains[k], self.x_ref[k].copy()
            u_ff, u_prev_ref = self.u_ref[k + 1], self.u_ref[k]
        else:  # past the plan: hold upright with the final gain until the LQR catches
            gain, x_ref, u_ff, u_prev_ref = self.lqr.final_gain, np.zeros(N_STATE), 0.0, 0.0
        x_ref[0] += self.arm_offset
        error = np.asarray(x, dtype=float) - x_ref
        error[1:3] = wrap_angle(error[1:3])
        if np.max(np.abs(error[1:3])) > math.radians(self.params.abort_deg):
            self.phase = 'settle'
            return self.desired_arm_acceleration(x)
        self.step += 1
        u = u_ff - gain @ np.concatenate([error, [self.previous - u_prev_ref]])
        self.previous = float(u)
        return self.previous

    def command(self, x: Array) -> float:
        torque = arm_torque_for_acceleration(self.rig.plant, x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


def make_serial_swing_up(rig: Rig, p: SerialSwingParams) -> SwingUpLaw:
    """The configured serial swing-up law; the supervisor prepares it for its sample period."""
    return TrajectorySwingUp(rig, p)
