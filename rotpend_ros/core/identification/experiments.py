"""Identification experiments as pure per-sample command laws, safe on a real rig.

Each experiment is stepped once per sample with (t, positions, velocities) in contract
conventions and returns the command in volts.  It first checks over ``rest_samples`` samples
that the rig is at rest (pendulums hanging within ``hanging_tolerance``, arm inside its window,
the angles' spread over the window below ``rest_rate`` times its length, no sample clearly
moving) and refuses to start otherwise; while running it returns 0 V and stops for good on
an arm-window breach, a non-finite input or :meth:`Experiment.fault`.
``status`` and ``message`` say what happened; ``done`` is true once nothing more will be
commanded.  :func:`run_experiment` drives one against the core simulation.
"""
from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import signal

from rotpend_ros.core.identification.recorded import Trajectory
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig

if TYPE_CHECKING:  # only the types are needed here
    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.core.sim.simulation import PlantSimulator


#: smallest angle spread over the rest window that is not yet motion, rad (3 counts of 2048)
REST_SPREAD_FLOOR = 0.01


class ExperimentRefused(RuntimeError):
    """The rig was not at rest when the experiment was to start."""


class Status(str, enum.Enum):
    """Where an experiment is."""

    CHECKING = 'checking'
    RUNNING = 'running'
    DONE = 'done'
    REFUSED = 'refused'
    STOPPED = 'stopped'


@dataclass(frozen=True)
class ExperimentLimits:
    """The rig's limits and the at-rest test.

    Attributes
    ----------
    voltage_limit : float
        Largest command magnitude, V.
    arm_window : float
        The arm must stay within +-arm_window of its calibrated zero, rad.
    rest_samples : int
        Samples over which rest is checked before anything is commanded.
    hanging_tolerance : float
        Largest pendulum distance from hanging (pi) at rest, rad.
    rest_rate : float
        Largest mean joint rate at rest, rad/s (judged on the angles' spread over the rest
        window: one encoder count reads as a much larger rate through the velocity filter).
    """

    voltage_limit: float
    arm_window: float
    rest_samples: int = 50
    hanging_tolerance: float = 0.05
    rest_rate: float = 0.1

    @classmethod
    def from_config(cls, cfg: 'RigConfig', arm_window: float | None = None,
                    **kwargs: float) -> 'ExperimentLimits':
        """The rig's limits from its config: ``actuator.voltage_limit`` and, unless given, the
        controller's ``arm_soft_limit`` as the arm window (inside its latched hard limit)."""
        window = cfg.values['controller.arm_soft_limit'] if arm_window is None else arm_window
        return cls(cfg.values['actuator.voltage_limit'], window, **kwargs)

    def __post_init__(self) -> None:
        for name in ('voltage_limit', 'arm_window', 'hanging_tolerance', 'rest_rate'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'experiment limit {name} must be positive, '
                                 f'got {getattr(self, name)!r}')
        if self.rest_samples < 1:
            raise ValueError(f'rest_samples must be >= 1, got {self.rest_samples!r}')


def hanging_error(angles: Array) -> Array:
    """Distance of pendulum angles from hanging (pi, modulo 2 pi), rad."""
    return np.abs((np.asarray(angles, dtype=float) % (2.0 * math.pi)) - math.pi)


class Experiment(ABC):
    """Rest check, limits and stop logic; subclasses write :meth:`command`."""

    name = 'experiment'

    def __init__(self, limits: ExperimentLimits) -> None:
        self.limits = limits
        self.status = Status.CHECKING
        self.message = 'checking that the rig is at rest'
        self._checked = 0
        self._window: list[tuple[float, Array]] = []
        self.t_start = 0.0
        self.arm_start = 0.0

    @property
    def done(self) -> bool:
        """True once the experiment will command nothing but 0 V."""
        return self.status in (Status.DONE, Status.REFUSED, Status.STOPPED)

    def fault(self, reason: str) -> None:
        """Stop now (a driver fault, Ctrl-C): 0 V from here on."""
        if not self.done:
            self._stop(Status.STOPPED, f'stopped: {reason}')

    def _stop(self, status: Status, message: str) -> float:
        self.status, self.message = status, message
        return 0.0

    def step(self, t: float, positions: Array, velocities: Array) -> float:
        """Command (V) for the sample at ``t`` (s) with joint angles (rad) and rates (rad/s)."""
        if self.done:
            return 0.0
        positions = np.asarray(positions, dtype=float)
        velocities = np.asarray(velocities, dtype=float)
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))
                and math.isfinite(t)):
            return self._stop(Status.STOPPED, 'stopped: non-finite joint state')
        arm = positions[0]
        if self.status == Status.CHECKING:
            return self._check_rest(t, positions, velocities)
        if abs(arm) > self.limits.arm_window:
            return self._stop(Status.STOPPED, f'stopped: arm at {arm:.3f} rad is outside the '
                                              f'+-{self.limits.arm_window} rad window')
        volts = self.command(t - self.t_start, positions, velocities)
        if volts is None:
            return self._stop(Status.DONE, f'{self.name} done after {t - self.t_start:.2f} s')
        limit = self.limits.voltage_limit
        return max(-limit, min(limit, float(volts)))

    def _check_rest(self, t: float, positions: Array, velocities: Array) -> float:
        lim = self.limits
        problems = []
        tilt = hanging_error(positions[1:])
        if np.any(tilt > lim.hanging_tolerance):
            problems.append(f'pendulum {np.degrees(tilt.max()):.1f} deg from hanging '
                            f'(tolerance {np.degrees(lim.hanging_tolerance):.1f} deg)')
        if abs(positions[0]) > lim.arm_window:
            problems.append(f'arm at {positions[0]:.3f} rad outside its +-{lim.arm_window} rad '
                            'window')
        # One encoder count between two samples already reads as a rate of a few tenths of a
        # rad/s through the velocity filter, so a single sample only refuses a clear motion;
        # rest itself is judged on the angles' spread over the whole check window.
        if np.any(np.abs(velocities) > 10.0 * lim.rest_rate):
            problems.append(f'joints moving ({np.abs(velocities).max():.3g} rad/s)')
        self._window.append((t, positions.copy()))
        if not problems and len(self._window) >= lim.rest_samples:
            spread = np.ptp(np.array([q for _, q in self._window]), axis=0).max()
            span = self._window[-1][0] - self._window[0][0]
            allowed = max(lim.rest_rate * span, REST_SPREAD_FLOOR)
            if spread > allowed:
                problems.append(f'joints moving ({spread:.4f} rad within {span:.3f} s, rest '
                                f'below {allowed:.4f} rad: {lim.rest_rate} rad/s)')
        if problems:
            return self._stop(Status.REFUSED, f'{self.name} refused to start: the rig is not at '
                                              'rest: ' + '; '.join(problems))
        self._checked += 1
        if self._checked >= lim.rest_samples:
            self.status, self.message = Status.RUNNING, f'{self.name} running'
            self.t_start, self.arm_start = t, float(positions[0])
            self.start(positions)
        return 0.0

    def start(self, positions: Array) -> None:
        """Called once when the rest check passes."""

    @abstractmethod
    def command(self, t: float, positions: Array, velocities: Array) -> float | None:
        """Command (V) ``t`` seconds after the start, or None when finished."""


class _ArmHold:
    """A weak PD on the arm angle (V): keeps the arm near where it started.

    Gains from the base model: the arm's inertia with the pendulums hanging and the drive gain
    give a loop of natural frequency ``bandwidth_hz`` and damping ratio 0.7.
    """

    def __init__(self, rig: Rig, bandwidth_hz: float) -> None:
        n = rig.n_dof
        inertia = rig.plant.mass_matrix(np.concatenate([[0.0], np.full(n - 1, math.pi)]))[0, 0]
        per_volt = rig.actuator.gains()[0]
        self.inertia, self.per_volt = inertia, per_volt  # kg m^2, N m/V
        w = 2.0 * math.pi * bandwidth_hz
        self.kp = inertia * w * w / per_volt
        self.kd = 2.0 * 0.7 * w * inertia / per_volt

    def __call__(self, arm: float, centre: float, arm_rate: float) -> float:
        return -self.kp * (arm - centre) - self.kd * arm_rate


def hanging_frequencies(rig: Rig) -> Array:
    """Natural frequencies of the pendulum modes about hanging rest, rad/s (ascending)."""
    n = rig.n_dof
    a, _ = rig.plant.linearise(np.concatenate([[0.0], np.full(n - 1, math.pi)]))
    imag = np.abs(np.linalg.eigvals(a).imag)
    return np.unique(np.round(imag[imag > 1e-6], 9))


class FreeDecay(Experiment):
    """Pendulums set swinging by the arm, then left alone to decay.

    For each pendulum mode of the base model (hanging natural frequency), up to ``cycles``
    periods of an arm voltage ``amplitude cos(w t)`` with the arm hold added, ended at the
    first whole period after a pendulum is ``target_amplitude`` from hanging; then 0 V for
    ``decay_time`` seconds.  A cosine over whole periods leaves the arm's rate where it
    started (a sine would add a mean rate, A / w, and walk the arm out of its window).
    The default 40 s of decay take a Furuta pendulum from 1 rad down to about 0.1 rad, where its
    Coulomb friction, not the viscous term, takes most of the energy of a swing: that contrast
    is what separates the two in the energy rows of the fit (20 s leave them confounded).
    """

    name = 'free_decay'

    def __init__(self, rig: Rig, limits: ExperimentLimits, amplitude: float = 2.0,
                 cycles: int = 8, target_amplitude: float = 1.0, decay_time: float = 40.0,
                 hold_bandwidth_hz: float = 0.1) -> None:
        super().__init__(limits)
        self.frequencies = hanging_frequencies(rig)
        if len(self.frequencies) == 0:
            raise ValueError('the base model has no oscillating pendulum mode about hanging')
        self.amplitude, self.cycles = amplitude, cycles
        self.target_amplitude, self.decay_time = target_amplitude, decay_time
        self.hold = _ArmHold(rig, hold_bandwidth_hz)
        self._mode = 0
        self._mode_start = 0.0
        self._swinging = False
        self._period = 0
        self._decay_start: float | None = None

    def command(self, t: float, positions: Array, velocities: Array) -> float | None:
        if self._decay_start is not None:
            return 0.0 if t - self._decay_start < self.decay_time else None
        w = self.frequencies[self._mode]
        phase = (t - self._mode_start) * w
        self._swinging |= bool(np.any(hanging_error(positions[1:]) > self.target_amplitude))
        period = int(phase // (2.0 * math.pi))
        boundary, self._period = period > self._period, period
        if boundary and (self._swinging or period >= self.cycles):
            self._mode += 1
            self._mode_start, self._period = t, 0
            if self._mode >= len(self.frequencies) or self._swinging:
                self._decay_start = t
            return 0.0
        return (self.amplitude * math.cos(phase)
                + self.hold(positions[0], self.arm_start, velocities[0]))


class ArmChirp(Experiment):
    """Logarithmic chirp of ``amplitude`` volts from ``f0_hz`` to ``f1_hz`` over ``duration``,
    the arm hold added (pendulums hanging)."""

    name = 'arm_chirp'

    def __init__(self, rig: Rig, limits: ExperimentLimits, amplitude: float = 1.5,
                 f0_hz: float = 0.3, f1_hz: float = 5.0, duration: float = 30.0,
                 hold_bandwidth_hz: float = 0.2) -> None:
        super().__init__(limits)
        if not 0.0 < f0_hz < f1_hz:
            raise ValueError(f'arm_chirp band must satisfy 0 < f0 < f1, got {f0_hz}, {f1_hz}')
        self.amplitude, self.f0, self.f1, self.duration = amplitude, f0_hz, f1_hz, duration
        self.hold = _ArmHold(rig, hold_bandwidth_hz)

    def command(self, t: float, positions: Array, velocities: Array) -> float | None:
        if t >= self.duration:
            return None
        wave = float(signal.chirp(t, self.f0, self.duration, self.f1, method='logarithmic'))
        return self.amplitude * wave + self.hold(positions[0], self.arm_start, velocities[0])


class ArmPrbs(Experiment):
    """Maximum-length pseudo-random binary sequence of +-``amplitude`` volts, each bit held
    ``1 / band_hz`` seconds (flat spectrum up to about 0.44 band_hz), the arm hold added."""

    name = 'arm_prbs'

    def __init__(self, rig: Rig, limits: ExperimentLimits, amplitude: float = 1.5,
                 band_hz: float = 8.0, duration: float = 30.0, bits: int = 9,
                 hold_bandwidth_hz: float = 0.2) -> None:
        super().__init__(limits)
        if not band_hz > 0.0:
            raise ValueError(f'arm_prbs band must be positive, got {band_hz}')
        self.amplitude, self.bit_time, self.duration = amplitude, 1.0 / band_hz, duration
        self.sequence = 2.0 * signal.max_len_seq(bits)[0].astype(float) - 1.0
        self.hold = _ArmHold(rig, hold_bandwidth_hz)

    def command(self, t: float, positions: Array, velocities: Array) -> float | None:
        if t >= self.duration:
            return None
        bit = self.sequence[int(t / self.bit_time) % len(self.sequence)]
        return self.amplitude * bit + self.hold(positions[0], self.arm_start, velocities[0])


class FrictionSweep(Experiment):
    """Slow voltage ramps, alternately positive and negative, for the arm's friction.

    Each leg ramps the command from 0 at ``ramp_rate`` V/s until the arm has travelled
    ``travel`` rad (default 0.6 of the arm window), reaches ``max_rate`` rad/s, or the command
    reaches the voltage limit; then the arm is braked (a rate feedback) to rest and the next leg
    ramps the other way.  Fast legs also swing the pendulum out (centrifugal), which is what
    resolves the pendulum's transverse inertia; keep ``travel`` plus the braking distance
    (about 1 rad from 8 rad/s at 10 V on the Furuta) inside the window.

    The arm is bounded by feedback on any rig: a leg also brakes once the arm's distance from
    where the experiment started plus its stopping distance (rate^2 / 2 a, with ``a`` the base
    model's deceleration at ``brake_volts`` times ``brake_margin``: a rig with half the
    model's torque per inertia still stops in time) would pass ``bound`` of the arm window, so
    legs that walk the arm outward, or a stronger or lighter rig than the model, stay inside.
    """

    name = 'friction_sweep'

    def __init__(self, rig: Rig, limits: ExperimentLimits, ramp_rate: float = 2.0,
                 travel: float | None = None, max_rate: float = 8.0, legs: int = 8,
                 brake_bandwidth_hz: float = 2.0, brake_volts: float | None = None,
                 bound: float = 0.9, brake_margin: float = 0.5) -> None:
        super().__init__(limits)
        travel = 0.6 * limits.arm_window if travel is None else travel
        if not 0.0 < travel < limits.arm_window:
            raise ValueError(f'friction_sweep travel {travel} rad must lie inside the arm '
                             f'window {limits.arm_window} rad')
        self.ramp_rate, self.travel, self.max_rate, self.legs = ramp_rate, travel, max_rate, legs
        if not (0.0 < bound <= 1.0 and 0.0 < brake_margin <= 1.0):
            raise ValueError(f'friction_sweep bound {bound} and brake_margin {brake_margin} '
                             'must lie in (0, 1]')
        hold = _ArmHold(rig, brake_bandwidth_hz)
        self.brake = hold.kd
        self.brake_volts = limits.voltage_limit if brake_volts is None else brake_volts
        #: rad/s^2 the brake is counted on (the model's at brake_volts, times the margin)
        self.deceleration = brake_margin * self.brake_volts * hold.per_volt / hold.inertia
        self.bound = bound * limits.arm_window
        self._leg = 0
        self._leg_start = 0.0
        self._leg_arm = 0.0
        self._braking = False

    def start(self, positions: Array) -> None:
        self._leg_arm = float(positions[0])

    def command(self, t: float, positions: Array, velocities: Array) -> float | None:
        arm, rate = positions[0], velocities[0]
        if self._braking:
            if abs(rate) < 0.05:
                self._braking = False
                self._leg += 1
                self._leg_start, self._leg_arm = t, float(arm)
                if self._leg >= self.legs:
                    return None
            return self._braking_volts(rate)
        direction = 1.0 if self._leg % 2 == 0 else -1.0
        volts = direction * self.ramp_rate * (t - self._leg_start)
        stopping = rate * rate / (2.0 * self.deceleration) if direction * rate > 0.0 else 0.0
        if (direction * (arm - self._leg_arm) > self.travel or abs(rate) > self.max_rate
                or abs(volts) >= self.limits.voltage_limit
                or direction * (arm - self.arm_start) + stopping > self.bound):
            self._braking = True
            return self._braking_volts(rate)
        return volts

    def _braking_volts(self, rate: float) -> float:
        return max(-self.brake_volts, min(self.brake_volts, -self.brake * rate))


EXPERIMENTS = {cls.name: cls for cls in (FreeDecay, ArmChirp, ArmPrbs, FrictionSweep)}


def run_experiment(sim: 'PlantSimulator', experiment: Experiment, max_duration: float,
                   source: str = '') -> Trajectory:
    """Run ``experiment`` in the core loop until it is done (or ``max_duration`` s).

    Returns the run as a recording would hold it: the measured angles and the command published
    after each sample (the simulator applies it one sample later, as the contract says).

    Raises
    ------
    ExperimentRefused
        If the experiment refused to start (the rig was not at rest); the message says why.
    """
    t, q, u = [], [], []
    names = sim.rig.plant.joint_names
    for _ in range(int(round(max_duration / sim.dt))):
        s = sim.sample()
        volts = experiment.step(s.t, s.position, s.velocity)
        t.append(s.t)
        q.append(s.position)
        u.append(volts)
        sim.advance(sim.accept(volts))
        if experiment.done:
            break
    if experiment.status == Status.REFUSED:
        raise ExperimentRefused(experiment.message)
    return Trajectory(np.asarray(t), np.asarray(q), np.asarray(u), names,
                      source or experiment.name, sim.delay_samples)
