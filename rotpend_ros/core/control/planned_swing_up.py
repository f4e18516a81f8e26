"""Furuta swing-up along a planned trajectory, with the energy law as its fallback.

The energy law (:class:`PflEnergySwingUp`) delivers the pendulum to the catch with the arm
turning at about 6.5 rad/s; stopping that arm takes the balance about a second of pendulum lean
(doc/controllers.md), so the pendulum is within 2 deg only 0.9 s after the catch.  A plan can
arrive with the arm at rest instead:

1. :func:`plan_furuta_swing_up` solves for the minimum-effort voltage profile, ``|V|`` <=
   ``plan_voltage`` (a value below the amplifier's limit leaves the tracking a margin), that
   takes the rig's full nonlinear volts-input model from hanging rest to upright rest with the
   arm back where it started, in ``plan_duration`` (trapezoidal collocation,
   :mod:`planning`); at +-10 V the Furuta rig's shortest is about 1.2 s;
2. :class:`~rotpend_ros.core.control.planning.TimeVaryingLqr` gives delay-compensated gains
   along it, ending in the upright LQR of the same weights;
3. :class:`PlannedSwingUp` tracks it from hanging rest and hands over to the balance LQR within
   ``handover_deg`` of upright.  Everywhere a plan does not fit (the pendulum not hanging at
   rest when swing-up starts, a tracking error beyond ``abort_deg``, a lost catch) the energy
   law takes over, which reaches the top from any state.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from rotpend_ros.core.control.swing_up import (EnergySwingParams, SwingUpLaw,
                                               make_energy_swing_up)
from rotpend_ros.core.control.planning import (Collocation, SwingUpTrajectory, TimeVaryingLqr,
                                               at_hanging_rest, cache_file, cached_plan,
                                               cached_tracking, rig_key, tracking_sample)
from rotpend_ros.core.measure.encoder import rest_positions
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array

#: bump when the planning problem changes, so stale disk-cached plans are not reused
PLAN_VERSION = 1


def volts_dynamics(rig: Rig):
    """dx/dt of the rig for a command in volts (the model the plan and its gains use)."""
    return rig.derivative


_PLANS: dict[tuple, SwingUpTrajectory] = {}
_TRACKING: dict[tuple, TimeVaryingLqr] = {}


def plan_furuta_swing_up(rig: Rig, p: EnergySwingParams) -> SwingUpTrajectory:
    """Minimum-effort swing-up of ``rig`` (volts input), cached in memory and on disk.

    Raises
    ------
    RuntimeError
        No trajectory within ``plan_voltage`` in ``plan_duration`` (give it more of either).
    """
    key = (PLAN_VERSION, rig_key(rig), p.plan_duration, p.plan_intervals, p.plan_voltage)
    if key not in _PLANS:
        n = rig.n_dof
        start = np.concatenate([rest_positions(n), np.zeros(n)])
        problem = Collocation(volts_dynamics(rig), start, np.zeros(2 * n), p.plan_duration,
                              p.plan_intervals, input_limit=p.plan_voltage)
        _PLANS[key] = cached_plan(problem, cache_file('furuta_swing_up', key))
    return _PLANS[key]


def furuta_tracking_lqr(rig: Rig, p: EnergySwingParams, dt: float) -> TimeVaryingLqr:
    """Tracking gains along :func:`plan_furuta_swing_up`'s plan, sampled every ``dt`` s."""
    key = (PLAN_VERSION, rig_key(rig), p.plan_duration, p.plan_intervals, p.plan_voltage,
           dt, tuple(p.track_q_weights), p.track_r_weight)
    if key not in _TRACKING:
        def design() -> TimeVaryingLqr:
            x_ref, u_ref = plan_furuta_swing_up(rig, p).sample(volts_dynamics(rig), dt)
            return TimeVaryingLqr(volts_dynamics(rig), x_ref, u_ref, dt, p.track_q_weights,
                                  p.track_r_weight)
        _TRACKING[key] = cached_tracking(cache_file('furuta_tracking', key),
                                         int(round(p.plan_duration / dt)), 2 * rig.n_dof,
                                         design)
    return _TRACKING[key]


class PlannedSwingUp(SwingUpLaw):
    """Track the planned swing-up from hanging rest, else the fallback (module docstring).

    Phases: ``start`` (decided on the first sample of a swing-up), ``track`` and ``fallback``.
    """

    def __init__(self, rig: Rig, p: EnergySwingParams, fallback: SwingUpLaw) -> None:
        self.rig, self.params, self.fallback = rig, p, fallback
        self.dt: float | None = None
        self.lqr: TimeVaryingLqr | None = None
        #: why this rig has no plan (the planner found none within plan_voltage in
        #: plan_duration), '' while it has one: every swing-up is then the fallback's
        self.plan_error = ''
        self.attempts = 0
        self.reset()

    def with_fallback(self, fallback: SwingUpLaw) -> 'PlannedSwingUp':
        """A copy of this law (its state included) with another fallback object."""
        law = copy.copy(self)
        law.fallback = fallback
        return law

    # --- SwingUpLaw ------------------------------------------------------------------------
    def prepare(self, dt: float) -> None:
        """Set the control sample period (s); the plan is made when first tracked."""
        self.fallback.prepare(dt)
        if self.dt != dt:
            self.dt, self.lqr = dt, None

    def reset(self) -> None:
        self.fallback.reset()
        self.phase = 'start'
        self.step = 0
        self.previous = 0.0
        self.arm_offset = 0.0

    def observe(self, x: Array) -> None:
        # The fallback's energy target adapts to how its own swings end; the plan's turning
        # points say nothing about that.
        if self.phase == 'fallback':
            self.fallback.observe(x)

    def fell(self) -> None:
        self.fallback.fell()

    def missed(self, samples: int) -> None:
        if self.phase == 'track':  # the plan's time went on; the plant held the last command
            self.step += samples

    def forget(self) -> None:
        self.fallback.forget()

    def warm_up(self) -> None:
        self.plan()

    def may_coast(self) -> bool:
        return self.phase != 'track'

    def catch_deg(self, configured: float) -> float:
        return self.params.handover_deg if self.phase == 'track' else configured

    # --- the law ---------------------------------------------------------------------------
    def plan(self) -> None:
        """Make (or load) the plan and its gains now instead of at the first tracked sample;
        a rig the planner finds no plan for (an identified or off-model one) swings up with
        the fallback instead, the reason in :attr:`plan_error`."""
        if self.dt is None:
            raise RuntimeError('PlannedSwingUp.prepare(dt) was not called')
        if self.lqr is None and not self.plan_error:
            dynamics = volts_dynamics(self.rig)
            try:
                self.trajectory = plan_furuta_swing_up(self.rig, self.params)
            except RuntimeError as err:  # the solver's verdict, not a bug: the rig is as it is
                self.plan_error = str(err)
                return
            self.x_ref, self.u_ref = self.trajectory.sample(dynamics, self.dt)
            self.lqr = furuta_tracking_lqr(self.rig, self.params, self.dt)

    def _begin(self, x: Array) -> None:
        """First sample of a swing-up: track from hanging rest, else the fallback."""
        if not at_hanging_rest(x, self.rig.n_dof, self.params.rest_deg, self.params.rest_rate):
            self.phase = 'fallback'
            return
        self.plan()
        if self.lqr is None:  # no plan for this rig (plan_error)
            self.phase = 'fallback'
            return
        # The plan is invariant to the arm angle: it starts, and ends, where the arm is.
        self.phase, self.step, self.arm_offset = 'track', 0, float(x[0])
        self.previous = 0.0
        self.attempts += 1

    def command(self, x: Array) -> float:
        x = np.asarray(x, dtype=float)
        if self.phase == 'start':
            self._begin(x)
        if self.phase == 'fallback':
            return self.fallback.command(x)
        # (past the plan the final gain holds upright until the handover)
        sample = tracking_sample(self.lqr, self.x_ref, self.u_ref, self.step, self.arm_offset,
                                 x)
        if np.max(np.abs(sample.error[1:self.rig.n_dof])) > math.radians(self.params.abort_deg):
            self.phase = 'fallback'
            return self.fallback.command(x)
        self.step += 1
        volts = sample.command(self.previous)
        # The delay state is the command the amplifier gets: the saturated one.
        limit = self.rig.voltage_limit
        self.previous = min(max(volts, -limit), limit)
        return self.previous


def make_furuta_swing_up(rig: Rig, p: EnergySwingParams) -> SwingUpLaw:
    """The Furuta rig's configured swing-up law (``swing_up.law``)."""
    energy = make_energy_swing_up(rig, p)
    return PlannedSwingUp(rig, p, energy) if p.law == 'planned' else energy
