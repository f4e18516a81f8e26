"""Multi-model LQR: one balance gain for every rig in a stated uncertainty set.

The nominal LQR is optimal for the nominal model only; a rig whose parameters are off, whose
command arrives a sample or two later than designed, and whose encoder quantises the angles,
is another linear system.  This design samples ``models`` linear models from the stated set
(every physical plant and actuator parameter times U(1 - spread, 1 + spread), a command delay
of 0 up to ``extra_delay_samples`` samples on top of the nominal one), and chooses the gain
row K (state gains and the delay-compensation gain of :class:`LqrDesign`) that minimises the
mean over the models of their closed-loop LQR costs, each normalised by the cost the nominal
LQR gain has on that model:

    J_i(K) = tr(P_i W) + (1 s / dt) tr(P_i E_i Sigma_n E_i'),
    P_i = Phi_i' P_i Phi_i + S' (Q + K' R K) S,  Phi_i = M_i - e_u K S,

where Phi_i is the closed loop of model i (state [x_k, u_(k-1), ..., u_(k-d_i)]), W = I the
covariance of a unit initial error, and the second term the cost of one second of
measurement noise (``noise_std``: the encoder's quantisation on the angles; the noise enters
the command through the state gains, E_i = -e_u K_x).  The optimiser is scipy's L-BFGS-B from
the nominal LQR gain with the analytic gradient

    dJ/dK = 2 (R K S Sigma S' - e_u' P Phi Sigma S') (+ the noise term's 2 (1 s/dt) e_u'Pe_u
    K_x Sigma_n),  Sigma = Phi Sigma Phi' + W_total,

(test/test_robust_lqr.py holds it to finite differences).  Every sampled closed loop is
checked stable at the end; a set that the nominal gain does not stabilise in every sample is
refused, since the descent cannot cross an unstable region.  The samples come from their own
random stream (:data:`DESIGN_STREAM`), disjoint from the draws of the score benchmark.
"""
from __future__ import annotations

import dataclasses
import math
import time
import zlib
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import minimize

from rotpend_ros.core.control.lqr import (delay_augmented, design_lqr, discretise, LqrDesign,
                                          LqrDesignError)
from rotpend_ros.core.control.planning import cache_file, load_arrays, rig_key, store_arrays
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array

#: spawn key of the design's random stream: numpy's SeedSequence mixes it into the pool, so the
#: design's samples share no stream with any generator seeded by a plain integer (the score
#: benchmark's draws, ``default_rng(case_seed)``)
DESIGN_STREAM = zlib.crc32(b'rotpend_ros robust_lqr design models')

#: parameters that are not properties of a rig (left at their nominal values), as the score
#: benchmark's model error leaves them
UNPERTURBED = frozenset({'g', 'coulomb_smoothing', 'current_limit'})


@dataclass(frozen=True)
class UncertaintySet:
    """What the robust design must hold.

    Attributes
    ----------
    spread : float
        Relative spread of every physical plant and actuator parameter (0.2: +-20 %).
    extra_delay_samples : int
        Command delay on top of the nominal one, up to this many samples.
    noise_std : (2n,) array or None
        Measurement noise per state, state units RMS (rad, rad/s); None: none.
    models : int
        Number of sampled models.
    seed : int
        Seed of the design's stream (:func:`design_rng`).
    """

    spread: float
    extra_delay_samples: int = 0
    noise_std: tuple[float, ...] | None = None
    models: int = 32
    seed: int = 0

    def check(self) -> None:
        """LqrDesignError naming the field that is out of range."""
        if not (math.isfinite(self.spread) and 0.0 <= self.spread < 1.0):
            raise LqrDesignError(f'design_uncertainty must be in [0, 1), got {self.spread}')
        if not 0 <= self.extra_delay_samples <= 10:
            raise LqrDesignError('design_delay_samples must be 0 to 10, got '
                                 f'{self.extra_delay_samples}')
        if self.models < 1:
            raise LqrDesignError(f'design_models must be at least 1, got {self.models}')


@dataclass(frozen=True)
class RobustLqrDesign:
    """A robust design and how it was reached.

    Attributes
    ----------
    design : LqrDesign
        The gains (``closed_loop``: the nominal model's eigenvalues with them).
    nominal_gain : (2n + 1,) array
        The nominal LQR's gain row, V per state unit, the start of the descent.
    mean_cost_ratio : float
        Mean over the models of J_i(K) / J_i(K_nominal) (below 1: better on the set).
    worst_radius, nominal_worst_radius : float
        Largest closed-loop spectral radius over the models with K and with K_nominal.
    design_s : float
        Wall time of the design (or of its read from the cache), s.
    from_cache : bool
        Read back from the disk cache (:func:`cached_robust_lqr`).
    """

    design: LqrDesign
    nominal_gain: Array
    mean_cost_ratio: float
    worst_radius: float
    nominal_worst_radius: float
    design_s: float
    from_cache: bool = False


def design_rng(seed: int) -> np.random.Generator:
    """The design's random generator for ``seed``: its own stream (:data:`DESIGN_STREAM`)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(DESIGN_STREAM,)))


def _scaled(params: object, rng: np.random.Generator, spread: float) -> object:
    """A copy of a params dataclass with every float field (but :data:`UNPERTURBED`) scaled
    by U(1 - spread, 1 + spread), in field order."""
    changes = {f.name: getattr(params, f.name) * float(rng.uniform(1.0 - spread, 1.0 + spread))
               for f in dataclasses.fields(params)
               if type(getattr(params, f.name)) is float and f.name not in UNPERTURBED}
    return dataclasses.replace(params, **changes)


def sample_rigs(rig: Rig, spread: float, count: int, rng: np.random.Generator) -> list[Rig]:
    """``count`` rigs with every physical parameter of ``rig`` scaled independently."""
    return [Rig(type(rig.plant)(_scaled(rig.plant.params, rng, spread)),
                type(rig.actuator)(_scaled(rig.actuator.params, rng, spread)),
                rig.voltage_limit) for _ in range(count)]


def design_samples(rig: Rig, uncertainty: UncertaintySet) -> list[tuple[Rig, int]]:
    """The design's models: (rig, command delay in samples) drawn from the design's stream
    for ``uncertainty.seed``, the rigs first, then their delays (1 up to 1 + extra)."""
    rng = design_rng(uncertainty.seed)
    rigs = sample_rigs(rig, uncertainty.spread, uncertainty.models, rng)
    return [(r, 1 + int(rng.integers(0, uncertainty.extra_delay_samples + 1))) for r in rigs]


@dataclass(frozen=True)
class _Model:
    """A sampled closed loop's fixed parts: Phi(K) = m - e_u K s."""

    m: Array     # open loop of [x_k, u_(k-1), ..., u_(k-d)] with u_k = 0
    s: Array     # selects the law's inputs [x_k, u_(k-1)]
    e_u: Array   # where u_k enters (the u_(k-1) slot of the next state)
    q: Array     # S' Q S of the state part


def _model(a_d: Array, b_d: Array, delay: int, q: Array) -> _Model:
    """The closed-loop parts of a model applying each command ``delay`` >= 1 samples late."""
    n2 = a_d.shape[0]
    size = n2 + delay
    m = np.zeros((size, size))
    m[:n2, :n2] = a_d
    m[:n2, size - 1] = b_d[:, 0]           # x_(k+1) = A x_k + B u_(k-delay)
    for j in range(1, delay):               # shift the older commands down
        m[n2 + j, n2 + j - 1] = 1.0
    s = np.zeros((n2 + 1, size))
    s[:n2, :n2] = np.eye(n2)
    s[n2, n2] = 1.0
    e_u = np.zeros((size, 1))
    e_u[n2, 0] = 1.0
    q_aug = np.zeros((n2 + 1, n2 + 1))
    q_aug[:n2, :n2] = q
    return _Model(m, s, e_u, s.T @ q_aug @ s)


def _cost(model: _Model, k: Array, r: float, noise: Array, noise_weight: float,
          gradient: bool) -> tuple[float, Array | None, float]:
    """J_i, dJ_i/dK (None unless asked) and the spectral radius of model i's loop with K."""
    phi = model.m - model.e_u @ k[None, :] @ model.s
    radius = float(np.max(np.abs(np.linalg.eigvals(phi))))
    if radius >= 1.0:
        return math.inf, None, radius
    n2 = noise.shape[0]
    qc = model.q + r * model.s.T @ np.outer(k, k) @ model.s
    p = solve_discrete_lyapunov(phi.T, qc)
    e = -model.e_u @ k[None, :n2]
    w = np.eye(phi.shape[0]) + noise_weight * e @ noise @ e.T
    cost = float(np.trace(p @ w))
    if not gradient:
        return cost, None, radius
    sigma = solve_discrete_lyapunov(phi, w)
    grad = 2.0 * (r * k @ model.s @ sigma @ model.s.T
                  - (model.e_u.T @ p @ phi @ sigma @ model.s.T)[0])
    grad[:n2] += 2.0 * noise_weight * float((model.e_u.T @ p @ model.e_u)[0, 0]) * (k[:n2] @ noise)
    return cost, grad, radius


def design_robust_lqr(rig: Rig, q_eq: Array, q_weights: Array, r_weight: float, dt: float,
                      uncertainty: UncertaintySet) -> RobustLqrDesign:
    """The multi-model LQR (module docstring) about ``q_eq`` at sample period ``dt`` (s).

    The nominal command delay is one sample (the simulator's and driver's timing).

    Parameters
    ----------
    rig : Rig
        The nominal rig.
    q_eq : (n,) array
        Equilibrium positions, rad.
    q_weights : (2n,) array
        State weights of the LQR cost, per state unit squared.
    r_weight : float
        Input weight, 1/V^2.
    dt : float
        Sample period, s.
    uncertainty : UncertaintySet
        The set the gain must hold.

    Raises
    ------
    LqrDesignError
        A bad field, a nominal design that fails, or a sampled model that the nominal gain
        leaves unstable (the message names how many).
    """
    start = time.perf_counter()
    uncertainty.check()
    nominal = design_lqr(rig, q_eq, q_weights, r_weight, dt, 1)
    n2 = 2 * rig.n_dof
    k0 = np.concatenate([nominal.k_state, [nominal.k_delay]])
    noise_std = np.zeros(n2) if uncertainty.noise_std is None else np.asarray(
        uncertainty.noise_std, dtype=float)
    if noise_std.shape != (n2,):
        raise LqrDesignError(f'noise_std needs {n2} values, got {noise_std.shape}')
    noise = np.diag(noise_std ** 2)
    noise_weight = 1.0 / dt  # one second of samples
    q = np.diag(np.asarray(q_weights, dtype=float))
    models = []
    for sampled, delay in design_samples(rig, uncertainty):
        a, b = sampled.linearise(q_eq)
        models.append(_model(*discretise(a, b, dt), delay, q))
    base = [_cost(m, k0, r_weight, noise, noise_weight, False) for m in models]
    unstable = sum(1 for c, _, _ in base if not math.isfinite(c))
    if unstable:
        raise LqrDesignError(
            f'the nominal LQR leaves {unstable} of {len(models)} sampled models unstable: '
            'lower controller.design_uncertainty or controller.design_delay_samples')
    scale = np.array([c for c, _, _ in base])

    def objective(k: Array) -> tuple[float, Array]:
        total, grad = 0.0, np.zeros_like(k)
        for m, s in zip(models, scale):
            cost, g, _ = _cost(m, k, r_weight, noise, noise_weight, True)
            if g is None:
                return 1e12, np.zeros_like(k)  # outside the stable set: the line search backs off
            total += cost / s
            grad += g / s
        return total / len(models), grad / len(models)

    # Scaled variables: the gains span three decades (arm angle to delay gain).
    unit = np.where(np.abs(k0) > 1e-3, k0, 1e-3)
    result = minimize(lambda z: _scaled_objective(objective, z, unit), np.ones_like(k0),
                      jac=True, method='L-BFGS-B', options={'maxiter': 200, 'gtol': 1e-7})
    k = result.x * unit
    final = [_cost(m, k, r_weight, noise, noise_weight, False) for m in models]
    if not all(math.isfinite(c) for c, _, _ in final):  # never worse than the start
        k, final = k0, base
    a_aug, b_aug = delay_augmented(nominal.a_d, nominal.b_d)
    eig = np.linalg.eigvals(a_aug - b_aug @ k[None, :])
    design = LqrDesign(k_state=k[:n2], k_delay=float(k[n2]), a_d=nominal.a_d,
                       b_d=nominal.b_d, closed_loop=eig, dt=dt)
    return RobustLqrDesign(
        design, k0, float(np.mean([c for c, _, _ in final] / scale)),
        max(r for _, _, r in final), max(r for _, _, r in base),
        time.perf_counter() - start)


def _scaled_objective(objective, z: Array, unit: Array) -> tuple[float, Array]:
    """``objective`` in the variables z = K / unit."""
    value, grad = objective(z * unit)
    return value, grad * unit


def closed_loop_radii(design: LqrDesign, rigs: list[Rig], q_eq: Array, delays: list[int]
                      ) -> list[float]:
    """Spectral radius of each rig's loop with ``design``'s gains, the rig applying commands
    ``delays[i]`` samples late (a check on models the design never saw)."""
    k = np.concatenate([design.k_state, [design.k_delay]])
    q = np.eye(design.a_d.shape[0])
    radii = []
    for rig, delay in zip(rigs, delays):
        a, b = rig.linearise(q_eq)
        model = _model(*discretise(a, b, design.dt), delay, q)
        phi = model.m - model.e_u @ k[None, :] @ model.s
        radii.append(float(np.max(np.abs(np.linalg.eigvals(phi)))))
    return radii


#: bump when the design problem changes, so stale disk-cached gains are not reused
DESIGN_VERSION = 1


def cached_robust_lqr(rig: Rig, q_eq: Array, q_weights: Array, r_weight: float, dt: float,
                      uncertainty: UncertaintySet) -> RobustLqrDesign:
    """:func:`design_robust_lqr`, read back from the disk cache of the swing-up plans
    (``ROTPEND_CACHE_DIR``) when every number it depends on is the same.

    A read-back design reports the time of the read as ``design_s`` and the nominal gain,
    cost ratio and radii stored with it.
    """
    start = time.perf_counter()
    key = (DESIGN_VERSION, rig_key(rig), tuple(np.asarray(q_eq, dtype=float).tolist()),
           tuple(np.asarray(q_weights, dtype=float).tolist()), float(r_weight), float(dt),
           dataclasses.astuple(uncertainty))
    path = cache_file('robust_lqr', key)
    stored = load_arrays(path, 'gain', 'nominal_gain', 'figures')
    if stored is not None:
        gain, nominal_gain, figures = stored
        n2 = 2 * rig.n_dof
        nominal = design_lqr(rig, q_eq, q_weights, r_weight, dt, 1)
        a_aug, b_aug = delay_augmented(nominal.a_d, nominal.b_d)
        design = LqrDesign(k_state=gain[:n2], k_delay=float(gain[n2]), a_d=nominal.a_d,
                           b_d=nominal.b_d, dt=dt,
                           closed_loop=np.linalg.eigvals(a_aug - b_aug @ gain[None, :]))
        return RobustLqrDesign(design, nominal_gain, float(figures[0]), float(figures[1]),
                               float(figures[2]), time.perf_counter() - start, True)
    result = design_robust_lqr(rig, q_eq, q_weights, r_weight, dt, uncertainty)
    d = result.design
    store_arrays(path, gain=np.concatenate([d.k_state, [d.k_delay]]),
                 nominal_gain=result.nominal_gain,
                 figures=np.array([result.mean_cost_ratio, result.worst_radius,
                                   result.nominal_worst_radius]))
    return result
