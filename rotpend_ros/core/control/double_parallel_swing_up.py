"""Swing-up of the parallel double pendulum: energy shaping of both pendulums at once (the
serial rig's swing-up settles its rods with the same law).

:class:`EnergyShapingSwingUp` drives several pendulum energies to their targets at once through
the arm acceleration (collocated partial feedback linearisation realises it as a torque).  With
V = 1/2 sum_j w_j (E_j - E_j*)^2 and dE_j/dt = g_j(x) th0_dd + (terms free of th0_dd), where
g_j is the plant's ``energy_input_gain``, the choice

    th0_dd* = sat(-k sum_j w_j (E_j - E_j*) g_j(x), a_max) - kp th0 - kd th0_dot

gives dV/dt = -k (sum_j w_j (E_j - E_j*) g_j)^2 <= 0 for the pumping part, so the same law
pumps one pendulum toward upright while it damps another toward hanging rest (paper 000's
objective: pendulum 1 up, pendulum 2 at rest below).  Two pendulums of different natural
frequency drift in and out of phase, which is what lets one law serve both targets.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from rotpend_ros.core.control.swing_up import (EnergyTargetAdapter, SwingUpLaw,
                                               arm_acceleration_gains,
                                               arm_torque_for_acceleration)
from rotpend_ros.core.measure.encoder import rest_positions
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec
from rotpend_ros.core.wrapping import wrap_angle


@dataclass(frozen=True)
class EnergyTerm:
    """One regulated energy: pendulum ``index`` toward ``target`` (J) with weight ``weight``."""

    index: int
    target: float
    weight: float = 1.0


class EnergyShapingSwingUp(SwingUpLaw):
    """Multi-pendulum energy shaping through the arm acceleration (see module docstring)."""

    def __init__(self, rig: Rig, terms: Sequence[EnergyTerm], accel_gain: float,
                 accel_limit: float, arm_kp: float, arm_kd: float,
                 adapter: EnergyTargetAdapter | None = None) -> None:
        self.rig = rig
        self.terms = tuple(terms)
        #: adapts the first term's target at its pendulum's turning points (None: fixed)
        self.adapter = adapter
        self.accel_gain = accel_gain
        self.accel_limit = accel_limit
        self.arm_kp = arm_kp
        self.arm_kd = arm_kd
        #: pendulum rate below which the pendulums count as at rest, rad/s
        self.kick_rate = 1e-3

    def targets(self) -> list[float]:
        """Each term's energy target, J (the first one adapted, with an adapter)."""
        out = [t.target for t in self.terms]
        if self.adapter is not None:
            out[0] = self.adapter.value
        return out

    def reset(self) -> None:
        if self.adapter is not None:
            self.adapter.reset()

    def forget(self) -> None:
        if self.adapter is not None:
            self.adapter.forget()

    def fell(self) -> None:
        if self.adapter is not None:
            self.adapter.fell()

    def observe(self, x: Array) -> None:
        if self.adapter is not None:
            index = self.terms[0].index
            self.adapter.observe(float(wrap_angle(x[index])), float(x[self.rig.n_dof + index]))

    def _far_from_targets(self, x: Array) -> bool:
        plant = self.rig.plant
        return any(abs(plant.pendulum_energy(x, t.index) - target) > 1e-3
                   for t, target in zip(self.terms, self.targets()))

    def shaping_signal(self, x: Array) -> float:
        """sum_j w_j (E_j - E_j*) g_j(x), J kg m^2 rad/s (d V/d th0_dd)."""
        plant = self.rig.plant
        return float(sum(t.weight * (plant.pendulum_energy(x, t.index) - target)
                         * plant.energy_input_gain(x, t.index)
                         for t, target in zip(self.terms, self.targets())))

    def desired_arm_acceleration(self, x: Array) -> float:
        """th0_dd* in rad/s^2."""
        n = self.rig.n_dof
        pump = np.clip(-self.accel_gain * self.shaping_signal(x),
                       -self.accel_limit, self.accel_limit)
        if np.all(np.abs(x[n + 1:]) < self.kick_rate) and self._far_from_targets(x):
            # At exact rest the shaping signal is zero and would stay zero: kick, as the
            # single-pendulum law's sign_nonzero does.
            pump = self.accel_limit
        return float(pump - self.arm_kp * x[0] - self.arm_kd * x[n])

    def command(self, x: Array) -> float:
        torque = arm_torque_for_acceleration(self.rig.plant, x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


def hanging_energy(rig: Rig, index: int) -> float:
    """Energy of pendulum ``index`` hanging at rest, J (the plant's own zero is upright)."""
    n = rig.n_dof
    x = np.concatenate([rest_positions(n), np.zeros(n)])
    return rig.plant.pendulum_energy(x, index)


@dataclass(frozen=True)
class ParallelSwingParams(arm_acceleration_gains(5000.0, 15.0, 2.0, 2.0,
                                                 'per unit of the shaping signal',
                                                 'rad/s^2 per J kg m^2 rad/s')):
    """Parallel double pendulum: pump pendulum 1 to upright, damp pendulum 2 to hanging."""

    energy_offset: float = field(default=0.01, metadata=spec(
        'pendulum 1 target energy E0 above upright rest (small positive beats friction)', 'J',
        -10.0, 10.0, read_only=False))
    damping_weight: float = field(default=20.0, metadata=spec(
        "weight of pendulum 2's energy (toward hanging rest) against pendulum 1's", '',
        0.0, 1e4, read_only=False))
    adapt_step: float = field(default=0.0, metadata=spec(
        "pendulum 1's E0 change after a swing that turns back in the upper half farther than "
        'adapt_miss_deg from upright (up) or passes over the top uncaught (down); 0: off', 'J',
        0.0, 1.0, read_only=False))
    adapt_max: float = field(default=0.0, metadata=spec(
        'largest adaptation of E0 either way', 'J', 0.0, 10.0, read_only=False))
    adapt_miss_deg: float = field(default=20.0, metadata=spec(
        'a turning point farther than this from upright raises E0', 'deg', 0.0, 90.0,
        read_only=False))


def make_parallel_swing_up(rig: Rig, p: ParallelSwingParams) -> SwingUpLaw:
    """Energy shaping: pendulum 1 to E0 (upright), pendulum 2 to its hanging-rest energy."""
    terms = (EnergyTerm(1, p.energy_offset, 1.0),
             EnergyTerm(2, hanging_energy(rig, 2), p.damping_weight))
    adapter = EnergyTargetAdapter(p.energy_offset, p.adapt_step, p.adapt_max,
                                  math.radians(p.adapt_miss_deg))
    return EnergyShapingSwingUp(rig, terms, p.accel_gain, p.accel_limit, p.arm_kp, p.arm_kd,
                                adapter)
