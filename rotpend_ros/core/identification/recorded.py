"""Recorded runs as identification sees them, and their zero-phase differentiation.

A :class:`Trajectory` is what a recording of the contract topics holds: sample instants, the
measured joint angles (contract conventions: arm first, pendulums 0 upright / pi hanging) and
the command published after each sample.  The contract's command delay is explicit: with
``delay_samples = d`` the command published after sample k acts over [t_(k+d), t_(k+d+1)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from rotpend_ros.core.plants.base import Array


#: two-sided 95 % quantile of the normal distribution (every interval identification reports)
Z95 = 1.959963984540054


class IdentificationError(ValueError):
    """The data cannot give what was asked; the message says what is missing."""


@dataclass(frozen=True)
class Trajectory:
    """One recorded run.

    Attributes
    ----------
    t : (N,) array
        Sample instants, s, strictly increasing and (nearly) uniform.
    q : (N, n) array
        Measured joint angles, rad, columns in ``joint_names`` order.
    u : (N,) array
        Command published after each sample, V (before the receiver's clamp).
    joint_names : tuple of str
        Joint names as on joint_states.
    source : str
        Label for messages and the written YAML (e.g. the recording's file name).
    delay_samples : int
        Samples between a sample and the application of the command computed from it.
    filled : (N,) bool array, optional
        Samples that were not received but filled in (interpolated angles); the fit leaves out
        the equations that depend on them.
    """

    t: Array
    q: Array
    u: Array
    joint_names: tuple[str, ...]
    source: str = 'trajectory'
    delay_samples: int = 1
    filled: Array | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        q = np.asarray(self.q, dtype=float)
        u = np.asarray(self.u, dtype=float)
        if q.ndim == 1:
            q = q[:, None]
        name = self.source
        if t.ndim != 1 or q.ndim != 2 or u.ndim != 1:
            raise IdentificationError(f'{name}: t and u must be 1-D and q 2-D (samples x joints)')
        if not len(t) == len(q) == len(u):
            raise IdentificationError(f'{name}: t, q and u have different lengths '
                                      f'({len(t)}, {len(q)}, {len(u)})')
        if q.shape[1] != len(self.joint_names):
            raise IdentificationError(f'{name}: q has {q.shape[1]} columns for '
                                      f'{len(self.joint_names)} joint names')
        if len(t) < 3:
            raise IdentificationError(f'{name}: too short ({len(t)} samples)')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.all(np.isfinite(u))):
            raise IdentificationError(f'{name}: contains NaN or inf')
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            raise IdentificationError(f'{name}: sample times are not strictly increasing')
        median = float(np.median(steps))
        if np.max(np.abs(steps - median)) > 0.5 * median:
            raise IdentificationError(
                f'{name}: non-uniform sampling (steps {steps.min():.4g} to {steps.max():.4g} s '
                f'around {median:.4g} s); resample before identification')
        if self.delay_samples < 0:
            raise IdentificationError(f'{name}: delay_samples must be >= 0')
        filled = np.zeros(len(t), dtype=bool) if self.filled is None \
            else np.asarray(self.filled, dtype=bool)
        if filled.shape != t.shape:
            raise IdentificationError(f'{name}: filled must have one flag per sample')
        object.__setattr__(self, 'filled', filled)
        object.__setattr__(self, 't', t)
        object.__setattr__(self, 'q', q)
        object.__setattr__(self, 'u', u)
        object.__setattr__(self, 'joint_names', tuple(self.joint_names))

    @property
    def dt(self) -> float:
        """Sample period, s (median step)."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Recorded time span, s."""
        return float(self.t[-1] - self.t[0])

    def applied(self, voltage_limit: float = np.inf) -> Array:
        """Command acting over [t_k, t_(k+1)) (zero-order hold), V, clamped to the limit.

        The first ``delay_samples`` intervals carry 0 V: nothing was commanded before the run.
        """
        u = np.clip(self.u, -voltage_limit, voltage_limit)
        d = self.delay_samples
        return np.concatenate([np.zeros(d), u[:len(u) - d]]) if d else u.copy()

    def reordered(self, names: tuple[str, ...]) -> 'Trajectory':
        """The same run with its joints in ``names`` order.

        Raises
        ------
        IdentificationError
            If a joint is missing, or the run has joints the model does not (another plant).
        """
        missing = [n for n in names if n not in self.joint_names]
        extra = [n for n in self.joint_names if n not in names]
        if missing or extra:
            parts = []
            if missing:
                parts.append('missing joints ' + ', '.join(missing))
            if extra:
                parts.append('joints the model does not have ' + ', '.join(extra))
            raise IdentificationError(
                f'{self.source}: recorded joints {list(self.joint_names)} do not match the '
                f"configured plant's {list(names)} ({'; '.join(parts)}): recorded from another "
                'plant type?')
        order = [self.joint_names.index(n) for n in names]
        return Trajectory(self.t, self.q[:, order], self.u, tuple(names), self.source,
                          self.delay_samples, self.filled)

    def split(self, fraction: float) -> tuple['Trajectory', 'Trajectory']:
        """The first ``fraction`` of the samples and the rest (e.g. fit and held-out)."""
        k = int(round(fraction * len(self.t)))
        if k < 3 or len(self.t) - k < 3:
            raise IdentificationError(f'{self.source}: too short to split at {fraction}')
        first = Trajectory(self.t[:k], self.q[:k], self.u[:k], self.joint_names,
                           f'{self.source}[:{k}]', self.delay_samples, self.filled[:k])
        # The held-out part keeps the commands queued before its first sample.
        rest = Trajectory(self.t[k:], self.q[k:], self.u[k:], self.joint_names,
                          f'{self.source}[{k}:]', self.delay_samples, self.filled[k:])
        return first, rest


@dataclass(frozen=True)
class Derivatives:
    """Zero-phase filtered angles, rates and accelerations, edges trimmed.

    Attributes
    ----------
    t : (M,) array
        Sample instants kept, s.
    q, qd, qdd : (M, n) arrays
        Angles (rad), rates (rad/s), accelerations (rad/s^2).
    volts : (M,) array
        Applied command at those instants, V, through the same filter (so input and outputs see
        the same phase and attenuation).
    index : (M,) array of int
        The samples of the trajectory kept.
    """

    t: Array
    q: Array
    qd: Array
    qdd: Array
    volts: Array
    index: Array


def trim_samples(dt: float, cutoff_hz: float) -> int:
    """Samples dropped at each end: where the filter's edge transient lives (3 / f_c)."""
    return int(np.ceil(3.0 / (cutoff_hz * dt)))


def zero_phase(x: Array, dt: float, cutoff_hz: float, order: int = 4) -> Array:
    """Butterworth low-pass run forward and backward (scipy ``sosfiltfilt``), along axis 0."""
    nyquist = 0.5 / dt
    if not 0.0 < cutoff_hz < nyquist:
        raise IdentificationError(f'filter cut-off {cutoff_hz} Hz must lie in (0, {nyquist}) Hz')
    sos = signal.butter(order, cutoff_hz, fs=1.0 / dt, output='sos')
    return signal.sosfiltfilt(sos, np.asarray(x, dtype=float), axis=0)


def differentiate(traj: Trajectory, cutoff_hz: float = 15.0,
                  voltage_limit: float = np.inf) -> Derivatives:
    """Rates and accelerations of a run from its angles alone.

    The angles are low-passed without phase (zero-phase Butterworth) and differentiated by
    central differences; the applied command, a zero-order hold over each sample interval, is
    centred on the sample instants (mean of the two intervals that meet there) and passed
    through the same filter.  ``trim_samples`` are dropped at both ends.

    Parameters
    ----------
    traj : Trajectory
        The run.
    cutoff_hz : float
        Filter cut-off, Hz: above the motion's bandwidth, below the quantisation noise.
    voltage_limit : float
        Receiver clamp applied to the commands, V.
    """
    dt = traj.dt
    trim = trim_samples(dt, cutoff_hz)
    if len(traj.t) <= 2 * trim + 10:
        raise IdentificationError(
            f'{traj.source}: too short ({traj.duration:.3g} s, {len(traj.t)} samples) for '
            f'a {cutoff_hz} Hz zero-phase filter (needs more than {2 * trim + 10} samples)')
    q = zero_phase(traj.q, dt, cutoff_hz)
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    applied = traj.applied(voltage_limit)
    centred = 0.5 * (applied + np.concatenate([[0.0], applied[:-1]]))
    volts = zero_phase(centred, dt, cutoff_hz)
    keep = slice(trim, len(traj.t) - trim)
    return Derivatives(traj.t[keep], q[keep], qd[keep], qdd[keep], volts[keep],
                       np.arange(len(traj.t))[keep])
