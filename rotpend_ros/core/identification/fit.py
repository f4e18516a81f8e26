"""Least-squares identification of a rig's parameters from recorded runs.

The regressor form ``Y theta = 0`` (:mod:`.regressor`) is homogeneous: every inertial
parameter, every friction coefficient and the drive gain scale together, so one base parameter
must be fixed from a measurement (the *anchor*): the pendulum's static moment ``m g l`` (mass
weighed, centre of mass found by balancing the rod on an edge: the default) or the drive gain
``K_T K_A`` (amplifier and motor constants measured on the bench).  A pendulum mass alone does
not fix the scale: with m2 held, scaling every base parameter by s is matched by l21 -> s l21,
I2x, I2z, I1z and K_A re-solved, so it leaves the data unchanged.

The fit is weighted least squares over all joint rows (each row type weighted by its residual
spread from a first ordinary pass), on samples decimated to about the filter's bandwidth so the
residuals are close to independent, plus the same equations in energy form (integrated
against the joint rates over whole swings: friction as work, no stiction exclusion), which
resolve the small pendulum friction; the 95 % intervals come from the residual variance and
``(Y' W Y)^-1``, propagated to the physical parameters by their Jacobian.  Base parameters the
data does not resolve (interval wider than the value, or a physically impossible sign) are held
at the base config's value and reported with the reason; a regressor whose conditioning is
beyond ``max_condition`` raises: the runs are not exciting enough.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import ndimage

from rotpend_ros.core.model.actuators import CurrentAmplifier
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.decay import DecayFit, fit_decay
from rotpend_ros.core.identification.regressor import base_parameters, base_values, regressor
from rotpend_ros.core.identification.recorded import (Z95, Derivatives, IdentificationError,
                                                      Trajectory, differentiate)
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array


@dataclass(frozen=True)
class Estimate:
    """One identified (or held) value.

    Attributes
    ----------
    name : str
        Base parameter name, or the flat config key (``plant.i2x``).
    value, nominal : float
        Identified (or held) value and the base config's value, in ``unit``.
    low, high : float
        95 % confidence interval (equal to ``value`` when held).
    status : str
        ``fitted``; ``measured`` (given to :func:`identify`, written with the fit); ``held``
        (at the base config's value); or ``check`` (a measured geometric value recomputed
        from the fit; not written).
    reason : str
        Why it is held, or how it was obtained.
    """

    name: str
    value: float
    nominal: float
    low: float
    high: float
    unit: str
    status: str
    reason: str = ''

    @property
    def half_width(self) -> float:
        """Half the 95 % interval, in ``unit``."""
        return 0.5 * (self.high - self.low)


@dataclass
class IdentificationResult:
    """What :func:`identify` found."""

    plant_type: str
    anchor: str
    sources: list[str]
    base: dict[str, Estimate]
    physical: dict[str, Estimate]
    condition_number: float
    rows: int
    residual_rms: dict[str, float]
    validation: dict[str, dict[str, float]] = field(default_factory=dict)

    def updates(self) -> dict[str, float]:
        """Flat config keys and values to write: the fitted and the measured ones."""
        return {k: e.value for k, e in self.physical.items()
                if e.status in ('fitted', 'measured')}

    def config(self, cfg: RigConfig) -> RigConfig:
        """``cfg`` with the fitted and measured values put in."""
        return cfg.with_values(**{k.replace('.', '__'): v for k, v in self.updates().items()})

    def summary(self) -> str:
        """A table of every physical value: nominal, identified, interval, status."""
        lines = [f'{self.plant_type}: {self.rows} equations from {", ".join(self.sources)}; '
                 f'{self.anchor}; condition number {self.condition_number:.3g}']
        lines.append(f'{"parameter":28s} {"nominal":>12s} {"identified":>12s} '
                     f'{"95 % interval":>27s}  status')
        for e in self.physical.values():
            interval = f'[{e.low:.5g}, {e.high:.5g}]' if e.status == 'fitted' else ''
            lines.append(f'{e.name:28s} {e.nominal:12.5g} {e.value:12.5g} {interval:>27s}  '
                         f'{e.status}{": " + e.reason if e.reason else ""}')
        for source, metrics in self.validation.items():
            lines.append(f'validation on {source}: ' + ', '.join(
                f'{k} {v:.4g}' for k, v in metrics.items()))
        return '\n'.join(lines)


@dataclass(frozen=True)
class _PlantRecipe:
    """How one plant type is identified: equations used, anchors, map to config keys."""

    rows: tuple[int, ...]
    anchors: Callable[[str, Mapping[str, float]], dict[str, tuple[float, str]]]
    physical: Callable[[Mapping[str, float], Mapping[str, float], str], dict[str, float]]
    checks: Callable[[Mapping[str, float], Mapping[str, float]], dict[str, tuple[str, float]]]
    structural: Callable[[str], dict[str, str]]


# --- Furuta ---------------------------------------------------------------------------------
def _furuta_anchors(anchor: str, v: Mapping[str, float]) -> dict[str, tuple[float, str]]:
    if anchor.startswith('pendulum'):
        return {'gravity': (v['plant.m2'] * v['plant.g'] * v['plant.l21'],
                            'anchor: m2 g l21 from the measured m2 and l21')}
    return {'drive_gain': (v['actuator.k_t'] * v['actuator.k_a'],
                           'anchor: K_T K_A from the measured motor and amplifier constants')}


def _furuta_physical(th: Mapping[str, float], v: Mapping[str, float],
                     anchor: str) -> dict[str, float]:
    m2, g = v['plant.m2'], v['plant.g']
    l21 = th['gravity'] / (m2 * g)
    m2l2 = m2 * l21 ** 2
    out = {
        'plant.i2x': th['pendulum_inertia'] - m2l2,
        'plant.i2z': th['tilt_inertia'] - m2l2 + v['plant.i2y'],
        'plant.i1z': (th['arm_inertia'] - v['plant.rotor_inertia'] - v['plant.m1']
                      * v['plant.l11'] ** 2 - m2 * v['plant.l1'] ** 2 - v['plant.i2y']),
        'plant.arm_viscous': th['arm_viscous'] - v['plant.motor_viscous'],
        'plant.arm_coulomb': th['arm_coulomb'] - v['plant.motor_coulomb'],
        'plant.pendulum_viscous': th['pendulum_viscous'],
        'plant.pendulum_coulomb': th['pendulum_coulomb'],
    }
    if anchor == 'gain':
        out['plant.l21'] = l21
    elif anchor == 'pendulum:k_t':
        out['actuator.k_t'] = th['drive_gain'] / v['actuator.k_a']
    else:
        out['actuator.k_a'] = th['drive_gain'] / v['actuator.k_t']
    return out


def _furuta_checks(th: Mapping[str, float], v: Mapping[str, float]
                   ) -> dict[str, tuple[str, float]]:
    l21 = th['gravity'] / (v['plant.m2'] * v['plant.g'])
    return {'plant.l1': ('arm length from the coupling d / (m2 l21)',
                         th['coupling'] / (v['plant.m2'] * l21))}


def _furuta_structural(anchor: str) -> dict[str, str]:
    held = {
        'plant.m2': 'measured (weighed): the equations fix only m2 l21 and m2 l21^2 + I2x',
        'plant.rotor_inertia': 'only the total arm inertia is identifiable (into plant.i1z)',
        'plant.m1': 'only the total arm inertia is identifiable (into plant.i1z)',
        'plant.l11': 'only the total arm inertia is identifiable (into plant.i1z)',
        'plant.l1': 'measured (ruler); the fit recomputes it as a check',
        'plant.i2y': 'enters only as I2z - I2y (into plant.i2z)',
        'plant.motor_viscous': 'only arm + motor friction is identifiable (into plant.arm_*)',
        'plant.motor_coulomb': 'only arm + motor friction is identifiable (into plant.arm_*)',
    }
    if anchor == 'pendulum':
        held['plant.l21'] = 'measured (anchor m2 g l21: the equations are homogeneous)'
        held['actuator.k_t'] = 'datasheet: only K_T K_A is identifiable (into actuator.k_a)'
    elif anchor == 'pendulum:k_t':
        held['plant.l21'] = 'measured (anchor m2 g l21: the equations are homogeneous)'
        held['actuator.k_a'] = 'measured: only K_T K_A is identifiable (into actuator.k_t)'
    else:
        held['actuator.k_t'] = 'measured (anchor K_T K_A: the equations are homogeneous)'
        held['actuator.k_a'] = 'measured (anchor K_T K_A: the equations are homogeneous)'
    return held


# --- parallel double pendulum: the pendulum rows ------------------------------------------
def _parallel_anchors(anchor: str, v: Mapping[str, float]) -> dict[str, tuple[float, str]]:
    if not anchor.startswith('pendulum'):
        raise IdentificationError("double rigs are identified from the pendulum rows: anchor "
                                  "must be 'pendulum'")
    return {f'gravity{j}': (v[f'plant.m{j}'] * v['plant.g'] * v[f'plant.l{j}'],
                            f'anchor: m{j} g l{j} from the measured m{j} and l{j}')
            for j in (1, 2)}


def _parallel_physical(th: Mapping[str, float], v: Mapping[str, float],
                       anchor: str) -> dict[str, float]:
    out = {}
    for j in (1, 2):
        out[f'plant.j{j}'] = th[f'pendulum_inertia{j}'] - v[f'plant.m{j}'] * v[f'plant.l{j}'] ** 2
        out[f'plant.c{j}'] = th[f'pendulum_viscous{j}']
    out['plant.pendulum_coulomb'] = th['pendulum_coulomb']
    return out


def _parallel_checks(th: Mapping[str, float], v: Mapping[str, float]
                     ) -> dict[str, tuple[str, float]]:
    return {f'plant.disc_radius (pendulum {j})': (
        f'disc radius from the coupling m{j} l{j} L', th[f'coupling{j}']
        / (v[f'plant.m{j}'] * v[f'plant.l{j}'])) for j in (1, 2)}


def _double_structural(names: Sequence[str]) -> Callable[[str], dict[str, str]]:
    def held(anchor: str) -> dict[str, str]:
        return {n: 'measured (anchor of the pendulum rows)' if n.startswith(('plant.m', 'plant.l'))
                else 'enters the arm row only (pendulum rows identified)' for n in names}
    return held


# --- serial double pendulum: the rod rows -------------------------------------------------
def _serial_anchors(anchor: str, v: Mapping[str, float]) -> dict[str, tuple[float, str]]:
    if not anchor.startswith('pendulum'):
        raise IdentificationError("double rigs are identified from the pendulum rows: anchor "
                                  "must be 'pendulum'")
    return {'k7': (v['plant.m2'] * v['plant.l2'], 'anchor: m2 l2 from the measured m2 and l2')}


def _serial_physical(th: Mapping[str, float], v: Mapping[str, float],
                     anchor: str) -> dict[str, float]:
    outer = v['plant.m2'] + v['plant.mb']
    l1 = (th['k6'] - outer * v['plant.link1']) / v['plant.m1']
    return {
        'plant.j2': th['k5'] - v['plant.m2'] * v['plant.l2'] ** 2,
        'plant.l1': l1,
        'plant.j1': th['k2'] - v['plant.m1'] * l1 ** 2 - outer * v['plant.link1'] ** 2,
        'plant.c1': th['inner_viscous'],
        'plant.c2': th['outer_viscous'],
        'plant.rod_coulomb': th['rod_coulomb'],
    }


def _serial_checks(th: Mapping[str, float], v: Mapping[str, float]
                   ) -> dict[str, tuple[str, float]]:
    m2l2 = v['plant.m2'] * v['plant.l2']
    return {'plant.link1': ('inner rod length from k4 / (m2 l2)', th['k4'] / m2l2),
            'plant.l0': ('arm length from k3 / (m2 l2)', th['k3'] / m2l2)}


RECIPES: dict[str, _PlantRecipe] = {
    'furuta': _PlantRecipe((0, 1), _furuta_anchors, _furuta_physical, _furuta_checks,
                           _furuta_structural),
    'double_parallel': _PlantRecipe(
        (1, 2), _parallel_anchors, _parallel_physical, _parallel_checks,
        _double_structural(('plant.m1', 'plant.m2', 'plant.l1', 'plant.l2', 'plant.j0',
                            'plant.c0', 'plant.disc_coulomb'))),
    'double_serial': _PlantRecipe(
        (1, 2), _serial_anchors, _serial_physical, _serial_checks,
        _double_structural(('plant.m2', 'plant.l2', 'plant.j0', 'plant.c0',
                            'plant.arm_coulomb'))),
}


def _prepare(cfg: RigConfig, trajectories: Sequence[Trajectory], cutoff_hz: float
             ) -> tuple[list[Trajectory], list[Derivatives]]:
    if not trajectories:
        raise IdentificationError('no recordings given')
    names = cfg.plant().joint_names
    runs = [traj.reordered(names) for traj in trajectories]
    for traj in runs:
        if abs(traj.dt - cfg.dt) > 0.05 * cfg.dt:
            raise IdentificationError(
                f'{traj.source}: sampled every {traj.dt:.4g} s, the config says {cfg.dt:.4g} s '
                '(timing.sample_rate_hz): recorded from another rig?')
    limit = cfg.values['actuator.voltage_limit']
    return runs, [differentiate(traj, cutoff_hz, limit) for traj in runs]


def _moving(rates: Array, min_rate: float, margin: int) -> Array:
    """Per sample and joint: the joint moves faster than ``min_rate`` within +-margin samples."""
    moving = np.abs(rates) > min_rate
    if margin > 0:
        structure = np.ones((2 * margin + 1, 1), dtype=bool)
        moving = ndimage.binary_erosion(moving, structure, border_value=1)
    return moving


def _dilated(flags: Array, margin: int) -> Array:
    """``flags`` spread by +-margin samples (where the filter carries a bad sample)."""
    if margin <= 0 or not flags.any():
        return flags
    return ndimage.binary_dilation(flags, np.ones(2 * margin + 1, dtype=bool))


def _usable(cfg: RigConfig, traj: Trajectory, d: Derivatives, gain_margin: float,
            margin: int) -> Array:
    """Samples whose command the model covers and whose angles were received: no amplifier
    current limit reached and no filled-in sample within +-margin samples (the filter spreads
    a clipped pulse or an interpolated gap), even if the real amplifier gain is
    ``1 + gain_margin`` times the base config's."""
    actuator = cfg.actuator()
    if not isinstance(actuator, CurrentAmplifier):
        return ~_dilated(traj.filled, margin)[d.index]
    p = actuator.params
    applied = traj.applied(cfg.values['actuator.voltage_limit'])
    clipped = np.abs(p.k_a * (1.0 + gain_margin) * applied) >= p.current_limit
    return ~_dilated(clipped | traj.filled, margin)[d.index]


def _energy_rows(rig: Rig, d: Derivatives, joints: Sequence[int], usable: Array,
                 substep: int = 4, min_window: float = 1.0, min_path: float = 0.05
                 ) -> tuple[Array, Array]:
    """Each identified joint's equation times its rate, integrated over whole swings.

    The energy form of the same equations (Gautier's energy model): over a window the inertial
    and gravity terms integrate to differences of energy at its ends, exact for the filtered
    motion whatever the noise of the accelerations inside it, while friction integrates to its
    work, viscous ``c int qd^2`` and Coulomb ``Tc int |qd|``.  Unlike the pointwise rows these
    need no stiction exclusion (a stuck joint does no work), so a slow decay's many small
    swings, where Coulomb friction is most of the loss, all count.  A window runs from one
    turning point of the joint to a later one on the same side (whole cycles): an offset of
    the hanging angle (the encoder zero is only good to a fraction of a count) changes the
    potential energy at turning points on opposite sides by +-2 m g l A offset, which over a
    slow decay is as large as the Coulomb work, and cancels over a whole cycle.  Windows last
    at least ``min_window`` s, travel at least ``min_path`` rad and hold only usable samples;
    the integral is the trapezoid rule on every ``substep``-th sample.

    Returns
    -------
    (rows, joint) : (K, p) array and (K,) array of int
        Integrated regressor rows (J per unit base parameter) and the position in ``joints``
        of the joint each came from.
    """
    index = np.arange(0, len(d.t), substep)
    n_params = len(base_parameters(rig))
    if len(index) < 3:
        return np.zeros((0, n_params)), np.zeros(0, dtype=int)
    y = regressor(rig, d.q[index], d.qd[index], d.qdd[index], d.volts[index])
    dt = float(d.t[index[1]] - d.t[index[0]])
    ok = usable[index]
    out, kinds = [], []
    for r, j in enumerate(joints):
        rate = d.qd[index, j]
        power = y[:, j, :] * rate[:, None]
        turns = np.flatnonzero(np.sign(rate[1:]) != np.sign(rate[:-1])) + 1
        start = 0
        while start + 2 < len(turns):
            end = start + 2
            while end + 2 < len(turns) and (turns[end] - turns[start]) * dt < min_window:
                end += 2
            window = slice(turns[start], turns[end] + 1)
            if (turns[end] - turns[start]) * dt >= min_window and ok[window].all() \
                    and np.sum(np.abs(rate[window])) * dt > min_path:
                out.append(np.trapezoid(power[window], dx=dt, axis=0))
                kinds.append(r)
            start = end
    if not out:
        return np.zeros((0, n_params)), np.zeros(0, dtype=int)
    return np.array(out), np.array(kinds)


def _lstsq(a: Array, b: Array) -> Array:
    """Least squares on column-scaled ``a`` (the columns span orders of magnitude)."""
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0.0] = 1.0
    theta_s, *_ = np.linalg.lstsq(a / scale, b, rcond=None)
    return theta_s / scale


def _solve(y: Array, rhs: Array, rows: np.ndarray, n_row_types: int, reweight: bool
           ) -> tuple[Array, Array, Array, float]:
    """Least squares, optionally reweighted once per row type by the ordinary fit's residual
    spread (once only: iterating lets a row whose parameters all scale together shrink them
    toward zero).  Returns theta, its covariance, the residual spread per row type, cond."""
    theta = _lstsq(y, rhs)
    residual = rhs - y @ theta
    spread = np.array([np.sqrt(np.mean(residual[rows == j] ** 2)) if np.any(rows == j)
                       else 0.0 for j in range(n_row_types)])
    weights = np.ones(n_row_types)
    if reweight:
        weights = 1.0 / np.maximum(spread, 1e-12)
        w = weights[rows]
        theta = _lstsq(y * w[:, None], rhs * w)
    w = weights[rows]
    a = y * w[:, None]
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0.0] = 1.0
    singular = np.linalg.svd(a / scale, compute_uv=False)
    cond = float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf
    dof = max(1, len(rhs) - y.shape[1])
    sigma2 = float(np.sum(((rhs - y @ theta) * w) ** 2)) / dof
    cov = sigma2 * np.linalg.pinv(a.T @ a)
    return theta, cov, spread, cond


def identify(cfg: RigConfig, trajectories: Sequence[Trajectory], anchor: str = 'pendulum',
             measured: Mapping[str, float] | None = None, cutoff_hz: float = 6.0,
             min_rate: float = 0.2, stick_margin: float = 0.5, gain_margin: float = 0.5,
             max_condition: float = 1e4,
             min_equations_per_parameter: int = 20, reweight: bool = True,
             fit_gain: str = 'k_a', energy: bool = True, decay: bool = True
             ) -> IdentificationResult:
    """Fit the configured plant's parameters to recorded runs.

    Parameters
    ----------
    cfg : RigConfig
        Base config: plant type, the values held, the schema of the written file.
    trajectories : sequence of Trajectory
        The fit data (every run's equations are stacked).
    anchor : str
        ``'pendulum'``: the pendulum static moment (m2 and l21, weighed and measured) fixes
        the scale; ``'gain'`` (Furuta only): K_T and K_A do.
    measured : mapping, optional
        Flat config keys of measured values (``{'plant.m2': 0.145}``), overriding the base
        config's for the anchor and the held geometry.
    cutoff_hz : float
        Zero-phase filter cut-off for the derivatives, Hz.
    min_rate : float
        A joint's equation is used only where its rate exceeds this, rad/s: near rest its
        Coulomb friction is anywhere in [-Tc, Tc] (stiction), which no rate function models.
    stick_margin : float
        Also drop ``stick_margin / cutoff_hz`` seconds either side of such samples, where the
        filter smears the stuck phase into the motion.
    gain_margin : float
        Samples whose command would reach the amplifier's current limit with a gain this
        fraction above the base config's are left out (the clamp is not in the regressor).
    max_condition : float
        Largest acceptable condition number of the column-scaled regressor.
    min_equations_per_parameter : int
        Fewer (decimated) equations per free parameter than this is "too short".
    reweight : bool
        Weight each joint's equations by the inverse residual spread of an ordinary fit.
    fit_gain : str
        Furuta with the pendulum anchor: only K_T K_A is identifiable; ``'k_a'`` fits the
        amplifier gain with K_T held (datasheet), ``'k_t'`` the reverse.
    energy : bool
        Add the energy rows (:func:`_energy_rows`): each joint's equation integrated against
        its rate over whole swings (friction as work: the pendulum's friction resolved).
    decay : bool
        Then re-fit the pendulum's friction by output error on the free-decay envelope
        (:func:`rotpend_ros.core.identification.decay.fit_decay`), where the runs hold a decay:
        the energy rows charge the arm's sub-count slip to the pendulum.

    Raises
    ------
    IdentificationError
        Wrong joints or plant type, too short, or not exciting enough (what is missing named).
    """
    if anchor not in ('pendulum', 'gain'):
        raise IdentificationError(f"anchor must be 'pendulum' or 'gain', not {anchor!r}")
    if fit_gain not in ('k_a', 'k_t'):
        raise IdentificationError(f"fit_gain must be 'k_a' or 'k_t', not {fit_gain!r}")
    if anchor == 'pendulum' and fit_gain == 'k_t':
        anchor = 'pendulum:k_t'
    values = dict(cfg.values)
    for key, value in (measured or {}).items():
        if key not in values:
            raise IdentificationError(f'measured value {key!r} is not a parameter of the '
                                      f'{cfg.plant_type} config')
        values[key] = float(value)
    base_cfg = RigConfig(values)
    recipe = RECIPES[cfg.plant_type]
    rig = base_cfg.rig()
    params = base_parameters(rig)
    names = [p.name for p in params]
    nominal = base_values(rig)
    anchors = recipe.anchors(anchor, values)
    runs, derivs = _prepare(base_cfg, trajectories, cutoff_hz)
    step = max(1, int(round(0.25 / (cutoff_hz * base_cfg.dt))))
    margin = int(round(stick_margin / (cutoff_hz * base_cfg.dt)))

    blocks, row_types = [], []
    for traj, d in zip(runs, derivs):
        keep = np.flatnonzero(_usable(base_cfg, traj, d, gain_margin, margin))[::step]
        y = regressor(rig, d.q[keep], d.qd[keep], d.qdd[keep], d.volts[keep])
        moving = _moving(d.qd[:, list(recipe.rows)], min_rate, margin)[keep]
        blocks.append(y[:, list(recipe.rows), :][moving])
        row_types.append(np.broadcast_to(np.arange(len(recipe.rows)), moving.shape)[moving])
        if energy:
            usable = _usable(base_cfg, traj, d, gain_margin, margin)
            e_rows, e_kinds = _energy_rows(rig, d, recipe.rows, usable)
            blocks.append(e_rows)
            row_types.append(e_kinds + len(recipe.rows))
    n_types = 2 * len(recipe.rows) if energy else len(recipe.rows)
    y_all = np.vstack(blocks)
    rows = np.concatenate(row_types)

    held: dict[str, tuple[float, str]] = dict(anchors)
    # Structure, not data: a column that is zero at generic states does not enter the rows
    # used (the arm-row parameters of a double rig); a column the data leaves at zero is a
    # missing excitation and shows in the condition number instead.
    generic = np.random.default_rng(0).uniform(-2.0, 2.0, (4, 4, rig.n_dof))
    y_generic = regressor(rig, generic[0], generic[1], generic[2], generic[3][:, 0])
    for i, p in enumerate(params):
        if p.name not in held and not np.any(y_generic[:, list(recipe.rows), i]):
            held[p.name] = (nominal[p.name], 'does not enter the identified equations')
    if 'drive_damping' in names and 'drive_damping' not in held:
        held['drive_damping'] = (nominal['drive_damping'],
                                 'back-EMF damping is indistinguishable from arm viscous friction')
    sources = [traj.source for traj in runs]
    while True:
        free = [i for i, n in enumerate(names) if n not in held]
        if len(rows) < min_equations_per_parameter * len(free):
            total = sum(traj.duration for traj in runs)
            raise IdentificationError(
                f'too short: {len(rows)} equations from {total:.3g} s of data for '
                f'{len(free)} parameters (needs {min_equations_per_parameter * len(free)}; '
                'record longer runs)')
        known = np.array([held[n][0] if n in held else 0.0 for n in names])
        rhs = -y_all @ known
        theta_free, cov, spread, cond = _solve(y_all[:, free], rhs, rows, n_types, reweight)
        if not cond < max_condition:
            weakest = _weakest(y_all[:, free], [names[i] for i in free])
            raise IdentificationError(
                f'not exciting enough: condition number {cond:.3g} of the regressor exceeds '
                f'{max_condition:.3g}; least excited: {weakest} (add free_decay / arm_chirp / '
                f'friction_sweep runs: {", ".join(sources)})')
        half = Z95 * np.sqrt(np.maximum(np.diag(cov), 0.0))
        unresolved = [(half[k] / max(abs(theta_free[k]), 1e-300), k) for k in range(len(free))
                      if theta_free[k] <= 0.0 or half[k] > abs(theta_free[k])]
        if not unresolved:
            break
        _, k = max(unresolved)
        name = names[free[k]]
        held[name] = (nominal[name], f'not resolved by the data ({theta_free[k]:.3g} '
                                     f'+- {half[k]:.3g}): held at the base value')

    theta = {n: held[n][0] if n in held else 0.0 for n in names}
    for k, i in enumerate(free):
        theta[names[i]] = float(theta_free[k])
    base_est = {}
    for i, p in enumerate(params):
        if p.name in held:
            base_est[p.name] = Estimate(p.name, theta[p.name], nominal[p.name], theta[p.name],
                                        theta[p.name], p.unit, 'held', held[p.name][1])
        else:
            k = free.index(i)
            base_est[p.name] = Estimate(p.name, theta[p.name], nominal[p.name],
                                        theta[p.name] - half[k], theta[p.name] + half[k],
                                        p.unit, 'fitted', p.description)
    physical = _physical_estimates(recipe, theta, values, dict(cfg.values), anchor,
                                   [names[i] for i in free], cov, base_est, base_cfg)
    for key in measured or {}:
        e = physical.get(key)
        if e is None or e.status == 'held':
            unit = next(s.unit for s in base_cfg.specs if s.name == key)
            physical[key] = Estimate(key, values[key], float(cfg.values[key]), values[key],
                                     values[key], unit, 'measured',
                                     e.reason if e is not None else 'measured')
    joint_names = [cfg.plant().joint_names[r] for r in recipe.rows]
    labels = joint_names + [f'{n} energy' for n in joint_names] if energy else joint_names
    spread_named = {label: float(s) for label, s in zip(labels, spread)}
    result = IdentificationResult(cfg.plant_type, held[next(iter(anchors))][1], sources,
                                  base_est, physical, cond, len(rows), spread_named)
    if decay:
        _take_decay_fit(result, fit_decay(result.config(base_cfg), runs, cutoff_hz))
    return result


def _take_decay_fit(result: IdentificationResult, fit: DecayFit | None) -> None:
    """Replace the first stage's pendulum friction in ``result`` by the decay envelope's
    (a value the envelope does not resolve, interval wider than the value, stays)."""
    if fit is None:
        return
    for key, value in fit.values.items():
        half = fit.half_widths[key]
        if not 0.0 < half < value:
            continue
        old = result.physical[key]
        result.physical[key] = replace(
            old, value=value, low=value - half, high=value + half, status='fitted',
            reason=f'output error on the free-decay envelope ({fit.swings} half swings of '
                   f'{", ".join(fit.sources)}, rms {1e3 * fit.rms_rad:.2g} mrad; tanh-'
                   f'regularised Coulomb law assumed); energy rows gave {old.value:.4g}')


def _weakest(y: Array, names: Sequence[str]) -> str:
    scale = np.linalg.norm(y, axis=0)
    scale[scale == 0.0] = 1.0
    _, _, vt = np.linalg.svd(y / scale, full_matrices=False)
    direction = np.abs(vt[-1])
    order = np.argsort(direction)[::-1]
    return ', '.join(names[k] for k in order[:3] if direction[k] > 0.2) or names[order[0]]


def _physical_estimates(recipe: _PlantRecipe, theta: dict[str, float],
                        values: Mapping[str, float], config_values: Mapping[str, float],
                        anchor: str, free: list[str], cov: Array,
                        base_est: Mapping[str, Estimate], base_cfg: RigConfig
                        ) -> dict[str, Estimate]:
    """Map base parameters to config keys with intervals by the delta method."""
    spec = {s.name: s for s in base_cfg.specs}

    def evaluate(th: Mapping[str, float]) -> dict[str, float]:
        return recipe.physical(th, values, anchor)

    centre = evaluate(theta)
    every = list(theta)
    full = np.zeros((len(centre), len(every)))
    for k, name in enumerate(every):
        h = 1e-6 * max(abs(theta[name]), 1e-9)
        up = evaluate({**theta, name: theta[name] + h})
        down = evaluate({**theta, name: theta[name] - h})
        full[:, k] = [(up[key] - down[key]) / (2.0 * h) for key in centre]
    jac = full[:, [every.index(name) for name in free]]
    pcov = jac @ cov @ jac.T
    out: dict[str, Estimate] = {}
    for row, (key, value) in enumerate(centre.items()):
        unit = spec[key].unit
        nominal = float(config_values[key])
        if not np.any(jac[row]):
            reasons = sorted({f'{name}: {base_est[name].reason}'
                              for k, name in enumerate(every) if full[row, k]
                              and not base_est[name].reason.startswith('anchor')})
            out[key] = Estimate(key, nominal, nominal, nominal, nominal, unit, 'held',
                                '; '.join(reasons) or 'not identified')
            continue
        half = Z95 * math.sqrt(max(pcov[row, row], 0.0))
        low, high = spec[key].low, spec[key].high
        if (low is not None and value < low) or (high is not None and value > high):
            out[key] = Estimate(key, nominal, nominal, nominal, nominal, unit, 'held',
                                f'fit {value:.4g} +- {half:.3g} outside the allowed '
                                f'{spec[key].range_text()}: held at the base value')
            continue
        out[key] = Estimate(key, value, nominal, value - half, value + half, unit, 'fitted')
    for key, reason in recipe.structural(anchor).items():
        if key in spec:
            out[key] = Estimate(key, float(values[key]), float(config_values[key]),
                                float(values[key]), float(values[key]), spec[key].unit,
                                'held', reason)
    for key, (reason, value) in recipe.checks(theta, values).items():
        base_key = key.split(' ')[0]
        nominal = float(values[base_key])
        out[key] = Estimate(key, value, nominal, value, value, spec[base_key].unit, 'check',
                            f'{reason} (held at {nominal:.4g})')
    return out
