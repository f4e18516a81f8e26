"""Pendulum friction from the free-decay envelope: an output-error refinement of the fit.

Why a second stage: the equation-error fit (:mod:`.fit`) sees the joints only through their
2048-count encoders.  While the pendulum decays the arm reads one constant count, yet under the
tanh-regularised Coulomb law it still moves (about 2 mrad peak to peak), and the work its
friction takes is a large share of the pendulum's own Coulomb work (up to half of it): energy
rows charge that invisible arm work to the pendulum.  Simulating the model does not have that
blind spot: the arm's sub-count motion is part of the simulated state.  So the pendulum's
viscous and Coulomb terms are re-fitted by least squares (``scipy.optimize.least_squares``) on
the decay envelope: the half-swing amplitudes of the recorded pendulum against those of a
simulation of the identified model (every other parameter as the first stage fitted it) started
at the first turning point of the decay.  Amplitudes are compared swing by swing (by index, not
by time), so a small error in the pendulum's frequency does not enter; both signals pass the
same zero-phase filter and the same turning-point interpolation, so what the encoder's
quantisation leaves is noise, not bias.  Viscous friction takes a share of the amplitude per
swing, Coulomb friction a fixed amount: the amplitude falling from about 1 rad to 0.1 rad over
the 40 s decay separates them.

The model structure is the simulator's (Coulomb friction regularised with the configured
``coulomb_smoothing``); on a real rig that is an assumption, reported in the estimates' reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
from scipy import optimize

from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.identification.recorded import Z95, Trajectory, zero_phase
from rotpend_ros.core.plants.base import Array

if TYPE_CHECKING:  # only the type is needed here
    from rotpend_ros.core.config import RigConfig

#: half swings left out at each end of a segment (zero-phase filter edges)
EDGE_SWINGS = 2

#: per plant type: the pendulum joint whose swings are compared, and the unknowns of the
#: decay fit as (index in the kernels' parameter vector, config key written or None).  The
#: arm's Coulomb friction (arm + motor, entry 9) governs the arm's sub-count slip, so it is
#: fitted with the pendulum's pair, but as a nuisance: there it also absorbs the small errors of
#: the identified coupling terms, and the friction sweep's value (slipping arm) is the one kept.
DECAY_JOINTS: dict[str, int] = {'furuta': 1}
DECAY_UNKNOWNS: dict[str, tuple[tuple[int, str | None], ...]] = {
    'furuta': ((9, None), (7, 'plant.pendulum_viscous'), (10, 'plant.pendulum_coulomb')),
}


@dataclass(frozen=True)
class DecaySegment:
    """A stretch of a run with 0 V applied and the pendulums swinging.

    Attributes
    ----------
    traj : Trajectory
        The run it is part of.
    start, stop : int
        Sample range [start, stop) of the run: from the first turning point of the decay.
    """

    traj: Trajectory
    start: int
    stop: int


def decay_segments(traj: Trajectory, voltage_limit: float, lead: int,
                   min_duration: float = 10.0, min_amplitude: float = 0.1,
                   cutoff_hz: float = 6.0) -> list[DecaySegment]:
    """The stretches of ``traj`` with no applied command for at least ``min_duration`` s in
    which pendulum ``lead`` (joint index) swings more than ``min_amplitude`` rad from hanging, each
    starting at the pendulum's first turning point (1 s after the command stopped)."""
    applied = traj.applied(voltage_limit)
    quiet = np.concatenate([[False], applied == 0.0, [False]])
    edges = np.flatnonzero(np.diff(quiet.astype(np.int8)))
    segments = []
    settle = int(round(1.0 / traj.dt))
    for begin, end in zip(edges[::2], edges[1::2]):
        if (end - begin) * traj.dt < min_duration:
            continue
        e = _hanging_offset(traj.q[begin:end, lead])
        if np.max(np.abs(e)) < min_amplitude:
            continue
        filtered = zero_phase(e, traj.dt, cutoff_hz)
        turns = _turning_points(filtered)
        turns = turns[turns >= settle]
        if len(turns) >= 10:
            segments.append(DecaySegment(traj, begin + int(turns[0]), end))
    return segments


def _hanging_offset(angle: Array) -> Array:
    """Signed pendulum angle from hanging, rad, in (-pi, pi]."""
    return np.angle(np.exp(1j * (np.asarray(angle, dtype=float) - math.pi)))


def _turning_points(e: Array) -> Array:
    """Sample indices where the filtered angle ``e`` turns (rate changes sign)."""
    rate = np.diff(e)
    return np.flatnonzero(np.sign(rate[1:]) * np.sign(rate[:-1]) < 0) + 1


def half_swing_amplitudes(e: Array, dt: float, cutoff_hz: float = 6.0,
                          filled: Array | None = None) -> tuple[Array, Array]:
    """Amplitude of each half swing, rad: half the distance between successive turning points
    of the zero-phase filtered angle, each refined by a parabola through its three samples.

    Returns the amplitudes and a flag per amplitude: True where neither turning point lies
    within 5 samples of a filled-in sample (``filled``), so the amplitude was measured.
    """
    filtered = zero_phase(e, dt, cutoff_hz)
    turns = _turning_points(filtered)
    turns = turns[(turns > 0) & (turns < len(filtered) - 1)]
    left, mid, right = filtered[turns - 1], filtered[turns], filtered[turns + 1]
    curvature = left - 2.0 * mid + right
    with np.errstate(divide='ignore', invalid='ignore'):
        shift = np.where(curvature != 0.0, 0.5 * (left - right) / curvature, 0.0)
    extremes = mid - 0.25 * (left - right) * shift
    amplitudes = 0.5 * np.abs(np.diff(extremes))
    measured = np.ones(len(amplitudes), dtype=bool)
    if filled is not None and np.any(filled):
        near = np.convolve(np.asarray(filled, dtype=float), np.ones(11), mode='same') > 0
        bad = near[turns]
        measured = ~(bad[:-1] | bad[1:])
    return amplitudes, measured


class _EnvelopeModel:
    """Simulated half-swing amplitudes of every segment for trial friction values."""

    def __init__(self, rig: FastRig, segments: Sequence[DecaySegment], lead: int,
                 indices: Sequence[int], substeps: int, cutoff_hz: float) -> None:
        self.rig, self.segments, self.lead, self.indices = rig, segments, lead, list(indices)
        self.substeps, self.cutoff_hz = substeps, cutoff_hz
        self.recorded: list[tuple[Array, Array]] = []
        self.starts: list[Array] = []
        for seg in segments:
            t = seg.traj
            q = zero_phase(t.q, t.dt, cutoff_hz)
            qd = np.gradient(q, t.dt, axis=0)
            self.starts.append(np.concatenate([q[seg.start], qd[seg.start]]))
            self.recorded.append(half_swing_amplitudes(
                _hanging_offset(t.q[seg.start:seg.stop, lead]), t.dt, cutoff_hz,
                t.filled[seg.start:seg.stop]))

    def amplitudes(self, values: Array) -> list[Array]:
        """Simulated half-swing amplitudes of the lead pendulum per segment, rad."""
        p = self.rig.packed.copy()
        p[self.indices] = values
        out = []
        for seg, x0 in zip(self.segments, self.starts):
            steps, dt = seg.stop - seg.start, seg.traj.dt
            states = kernels.rollout(self.rig.kind, p, x0, np.zeros(steps), dt, self.substeps)
            angle = states[:, self.lead]
            out.append(half_swing_amplitudes(_hanging_offset(angle), dt, self.cutoff_hz)[0])
        return out

    def residuals(self, values: Array) -> Array:
        """Simulated minus recorded amplitudes, swing by swing, rad (measured swings only)."""
        parts = []
        for simulated, (recorded, measured) in zip(self.amplitudes(values), self.recorded):
            m = min(len(simulated), len(recorded))
            padded = np.zeros(len(recorded))  # a simulation that stopped swinging: 0 rad
            padded[:m] = simulated[:m]
            # The filter's edge transients shape the first and last swings of both signals.
            inner = slice(EDGE_SWINGS, len(recorded) - EDGE_SWINGS)
            parts.append((padded - recorded)[inner][measured[inner]])
        return np.concatenate(parts)


@dataclass(frozen=True)
class DecayFit:
    """What :func:`fit_decay` found.

    Attributes
    ----------
    values, half_widths : dict
        Per config key: the fitted value and its 95 % half width, in the key's unit.
    nuisance : dict
        Per kernel parameter index: value and 95 % half width of a nuisance unknown.
    swings : int
        Half swings compared.
    rms_rad : float
        Residual rms of the amplitudes, rad.
    sources : tuple of str
        The runs whose decays were used.
    """

    values: dict[str, float]
    half_widths: dict[str, float]
    nuisance: dict[int, tuple[float, float]]
    swings: int
    rms_rad: float
    sources: tuple[str, ...]


def fit_decay(cfg: 'RigConfig', runs: Sequence[Trajectory], cutoff_hz: float = 6.0
              ) -> DecayFit | None:
    """Least-squares fit of the friction of ``cfg``'s model to the decays in ``runs``.

    Parameters
    ----------
    cfg : RigConfig
        The model with every other parameter as identified; its friction values are the
        starting point.
    runs : sequence of Trajectory
        Runs (joints in the model's order); those with a decay segment are used.
    cutoff_hz : float
        Zero-phase filter cut-off for the turning points, Hz.

    Returns
    -------
    DecayFit or None
        None when the plant type has no decay refinement or no run holds a decay.
    """
    unknowns = DECAY_UNKNOWNS.get(cfg.plant_type)
    if unknowns is None:
        return None
    lead = DECAY_JOINTS[cfg.plant_type]
    rig = FastRig.from_rig(cfg.rig())
    segments = [s for traj in runs
                for s in decay_segments(traj, rig.voltage_limit, lead, cutoff_hz=cutoff_hz)]
    if not segments:
        return None
    indices = [index for index, _ in unknowns]
    model = _EnvelopeModel(rig, segments, lead, indices, cfg.timing().substeps, cutoff_hz)
    start = np.maximum(rig.packed[indices], 1e-7)
    # Scaled unknowns (1 = the first stage's value), non-negative.
    fit = optimize.least_squares(lambda s: model.residuals(s * start), np.ones(len(indices)),
                                 bounds=(0.0, np.inf), diff_step=1e-3)
    dof = max(len(fit.fun) - len(indices), 1)
    variance = float(fit.fun @ fit.fun) / dof
    jac = fit.jac / start  # d residual / d kernel value
    half = Z95 * np.sqrt(np.maximum(np.diag(variance * np.linalg.pinv(jac.T @ jac)), 0.0))
    values, widths, nuisance = {}, {}, {}
    for (index, key), value, h in zip(unknowns, fit.x * start, half):
        if key is None:
            nuisance[index] = (float(value), float(h))
        else:
            values[key], widths[key] = float(value), float(h)
    return DecayFit(values, widths, nuisance, len(fit.fun), math.sqrt(variance),
                    tuple(dict.fromkeys(s.traj.source for s in segments)))
