"""How well an identified model reproduces a run it was not fitted on.

The model is simulated from the run's initial state (zero-phase filtered angles and rates at
the first sample the filter trusts) driven by the run's own commands, with the contract's
command delay, by the same RK4 step the core simulator uses (:meth:`Rig.step`; the simulator's
delay queue starts empty, while a held-out part of a run starts with a command in flight).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from rotpend_ros.core.identification.recorded import (IdentificationError, Trajectory,
                                                      differentiate, trim_samples)
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig

if TYPE_CHECKING:  # only the types are needed here
    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.core.identification.fit import IdentificationResult


def replay(rig: Rig, traj: Trajectory, substeps: int = 4, cutoff_hz: float = 6.0,
           horizon: float | None = None) -> tuple[Array, Array]:
    """Simulated angles of ``rig`` driven by the run's commands.

    Parameters
    ----------
    rig : Rig
        The model to simulate (its voltage limit clamps the commands).
    traj : Trajectory
        The run; joints in the model's order.
    substeps : int
        RK4 sub-steps per sample.
    cutoff_hz : float
        Filter cut-off used for the initial states, Hz.
    horizon : float, optional
        Restart the simulation from the recorded state every ``horizon`` seconds (open-loop
        arm motion with stiction drifts; None: one simulation over the whole run).

    Returns
    -------
    t : (M,) array
        The sample instants compared, s (the filter's edges trimmed).
    q : (M, n) array
        Simulated angles, rad.
    """
    traj = traj.reordered(rig.plant.joint_names)
    d = differentiate(traj, cutoff_hz, rig.voltage_limit)
    trim = trim_samples(traj.dt, cutoff_hz)
    applied = traj.applied(rig.voltage_limit)
    n = rig.n_dof
    every = len(d.t) if horizon is None else max(1, int(round(horizon / traj.dt)))
    out = np.zeros((len(d.t), n))
    x = np.zeros(2 * n)
    for k in range(len(d.t)):
        if k % every == 0:
            x = np.concatenate([d.q[k], d.qd[k]])
        out[k] = x[:n]
        x = rig.step(x, applied[trim + k], traj.dt, substeps)
    return d.t, out


def fit_metrics(rig: Rig, traj: Trajectory, substeps: int = 4, cutoff_hz: float = 6.0,
                horizon: float | None = None) -> dict[str, float]:
    """NRMSE (rms error / standard deviation of the recorded angle) and VAF (%) per joint.

    Returns ``{'<joint> nrmse': ..., '<joint> vaf_percent': ...}``.
    """
    traj = traj.reordered(rig.plant.joint_names)
    t, simulated = replay(rig, traj, substeps, cutoff_hz, horizon)
    first = int(np.searchsorted(traj.t, t[0]))
    recorded = traj.q[first:first + len(t)]
    out = {}
    for j, name in enumerate(rig.plant.joint_names):
        error = recorded[:, j] - simulated[:, j]
        spread = float(np.std(recorded[:, j]))
        if spread == 0.0:
            raise IdentificationError(f'{traj.source}: joint {name} does not move; no fit '
                                      'measure exists')
        out[f'{name} nrmse'] = float(np.sqrt(np.mean(error ** 2)) / spread)
        out[f'{name} vaf_percent'] = float(100.0 * (1.0 - np.var(error) / spread ** 2))
    return out


def identified_config(cfg: 'RigConfig', result: 'IdentificationResult') -> 'RigConfig':
    """The base config with the identification's fitted and measured values put in."""
    return result.config(cfg)


def validate(cfg: 'RigConfig', result: 'IdentificationResult', held_out: Sequence[Trajectory],
             horizon: float | None = None) -> dict[str, dict[str, float]]:
    """Fit measures of the identified model on held-out runs, stored in ``result.validation``
    (keyed by run) and returned; ``horizon`` as in :func:`replay`."""
    rig = identified_config(cfg, result).rig()
    substeps = cfg.timing().substeps
    for traj in held_out:
        result.validation[traj.source] = fit_metrics(rig, traj, substeps, horizon=horizon)
    return result.validation
