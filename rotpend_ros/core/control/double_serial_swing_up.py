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
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotpend_ros.core.control.double_parallel_swing_up import (EnergyShapingSwingUp, EnergyTerm,
                                                               hanging_energy)
from rotpend_ros.core.control.swing_up import (SwingUpLaw, arm_acceleration_gains,
                                               arm_torque_for_acceleration)
from rotpend_ros.core.control.planning import (Collocation, SwingUpTrajectory, TimeVaryingLqr,
                                               at_hanging_rest, cache_file, cached_plan,
                                               cached_tracking, tracking_sample)
from rotpend_ros.core.measure.encoder import rest_positions
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.plants.double_serial import DoubleSerialParams, DoubleSerialPlant
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec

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


#: bump when the planning problem changes, so stale disk-cached plans are not reused
PLAN_VERSION = 1


def cache_path(params: DoubleSerialParams, duration: float, intervals: int,
               tracking: tuple = ()) -> Path:
    """Where the plan for these parameters (or, with ``tracking`` = (dt, q weights, r weight),
    its tracking gains) is cached on disk."""
    key = (PLAN_VERSION, dataclasses.astuple(params), duration, intervals)
    if tracking:
        return cache_file('serial_tracking', key + tuple(tracking))
    return cache_file('serial_swing_up', key)


def _problem(params: DoubleSerialParams, duration: float, intervals: int) -> Collocation:
    """Hanging rest to upright rest of the acceleration-input model in ``duration``."""
    return Collocation(DoubleSerialPlant(params).acceleration_input_derivative, HANGING,
                       np.zeros(N_STATE), duration, intervals)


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
    return cached_plan(_problem(params, duration, intervals),
                       cache_path(params, duration, intervals))


@functools.lru_cache(maxsize=8)
def tracking_lqr(params: DoubleSerialParams, duration: float, intervals: int, dt: float,
                 q_weights: tuple[float, ...], r_weight: float) -> TimeVaryingLqr:
    """:class:`TimeVaryingLqr` along the plan of these parameters, sampled every ``dt`` s.

    Like the plan, a design artefact of the nominal parameters (2 s at 1 kHz), so cached in
    memory and on disk (see :func:`cache_path`).
    """
    def design() -> TimeVaryingLqr:
        dynamics = DoubleSerialPlant(params).acceleration_input_derivative
        x_ref, u_ref = plan_swing_up(params, duration, intervals).sample(dynamics, dt)
        return TimeVaryingLqr(dynamics, x_ref, u_ref, dt, q_weights, r_weight)

    path = cache_path(params, duration, intervals, (dt, tuple(q_weights), r_weight))
    return cached_tracking(path, int(round(duration / dt)), N_STATE, design)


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
        self.x_ref, self.u_ref = self.trajectory.sample(
            plant.acceleration_input_derivative, self.dt)
        self.lqr = tracking_lqr(plant.params, p.duration, p.intervals, self.dt,
                                tuple(p.track_q_weights), p.track_r_weight)

    def reset(self) -> None:
        """Start over: settle (if needed), then track from the first sample."""
        self.phase = 'settle'
        self.step = 0
        self.arm_offset = 0.0
        self.previous = 0.0
        self.attempts = 0

    def missed(self, samples: int) -> None:
        if self.phase == 'track':  # the plan's time went on; the plant held the last command
            self.step += samples

    def at_hanging_rest(self, x: Array) -> bool:
        """Rods within rest_deg of hanging and every rate below rest_rate."""
        return at_hanging_rest(x, 3, self.params.rest_deg, self.params.rest_rate)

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
        # (past the plan the final gain holds upright until the LQR catches)
        sample = tracking_sample(self.lqr, self.x_ref, self.u_ref, self.step, self.arm_offset,
                                 x)
        if np.max(np.abs(sample.error[1:3])) > math.radians(self.params.abort_deg):
            self.phase = 'settle'
            return self.desired_arm_acceleration(x)
        self.step += 1
        self.previous = sample.command(self.previous)
        return self.previous

    def command(self, x: Array) -> float:
        torque = arm_torque_for_acceleration(self.rig.plant, x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


def make_serial_swing_up(rig: Rig, p: SerialSwingParams) -> SwingUpLaw:
    """The configured serial swing-up law; the supervisor prepares it for its sample period."""
    return TrajectorySwingUp(rig, p)
