"""The switching controller's per-sample law on plain floats, and a compiled PFL swing-up.

:class:`FastSwitchingController` is a :class:`SwitchingController` (built by the same
config code, then taken over by :meth:`FastSwitchingController.from_controller`) whose hot path
works on Python floats instead of numpy calls on 1- to 6-element arrays (each numpy call on a
scalar costs a few microseconds; the law itself is a few dozen flops).  Modes, thresholds,
the arm reference, friction feed-forward and the swing-up hooks are the reference's, in the
same order; whatever is rare (the catch, an observer, a fault) is the reference code itself.
:class:`FastPflEnergySwingUp`, :class:`FastEnergyShapingSwingUp` and
:class:`FastTrajectorySwingUp` evaluate the PFL torque (and the energies) in the compiled
kernels.
test/test_fast.py replays reference runs of every rig through both and compares the commands.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from rotpend_ros.core.control.double_parallel_swing_up import EnergyShapingSwingUp
from rotpend_ros.core.control.lqr import LqrDesign
from rotpend_ros.core.control.planned_swing_up import PlannedSwingUp
from rotpend_ros.core.control.double_serial_swing_up import TrajectorySwingUp
from rotpend_ros.core.control.supervisor import Mode, SwitchingController
from rotpend_ros.core.control.swing_up import PflEnergySwingUp, sign_nonzero
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.wrapping import wrap_float


class _FastLaw:
    """Mixin: a swing-up law taken over from its reference object, arm torque compiled."""

    fast_rig: FastRig

    @classmethod
    def from_law(cls, law: PflEnergySwingUp | EnergyShapingSwingUp) -> '_FastLaw':
        """Take over ``law`` (its state and settings) with the fast evaluation."""
        fast = cls.__new__(cls)
        fast.__dict__.update(law.__dict__)
        fast.fast_rig = FastRig.from_rig(law.rig)
        if getattr(law, 'adapter', None) is not None:  # learnt state: its own, not shared
            fast.adapter = copy.copy(law.adapter)
        return fast


class FastPflEnergySwingUp(_FastLaw, PflEnergySwingUp):
    """PflEnergySwingUp with the arm torque from the compiled kernels."""

    def desired_arm_acceleration(self, x: Array) -> float:
        n = self.rig.n_dof
        energy_error = self.rig.plant.pendulum_energy(x, self.index) - self.energy_offset
        direction = sign_nonzero(float(x[n + self.index]) * math.cos(float(x[self.index])))
        pump = min(max(self.accel_gain * energy_error * direction, -self.accel_limit),
                   self.accel_limit)
        return float(pump - self.arm_kp * x[0] - self.arm_kd * x[n])

    def command(self, x: Array) -> float:
        torque = self.fast_rig.torque_for_arm_acceleration(x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


class FastEnergyShapingSwingUp(_FastLaw, EnergyShapingSwingUp):
    """EnergyShapingSwingUp with the energies, their input gains and the arm torque from the
    compiled kernels."""

    def _far_from_targets(self, x: Array) -> bool:
        energy = self.fast_rig.energy_and_gain
        return any(abs(energy(x, t.index)[0] - target) > 1e-3
                   for t, target in zip(self.terms, self.targets()))

    def shaping_signal(self, x: Array) -> float:
        total = 0.0
        for t, target in zip(self.terms, self.targets()):
            energy, gain = self.fast_rig.energy_and_gain(x, t.index)
            total += t.weight * (energy - target) * gain
        return total

    def desired_arm_acceleration(self, x: Array) -> float:
        n = self.rig.n_dof
        pump = min(max(-self.accel_gain * self.shaping_signal(x), -self.accel_limit),
                   self.accel_limit)
        if all(abs(v) < self.kick_rate for v in x[n + 1:].tolist()) and \
                self._far_from_targets(x):
            pump = self.accel_limit  # the reference's kick from exact rest
        return float(pump - self.arm_kp * x[0] - self.arm_kd * x[n])

    def command(self, x: Array) -> float:
        torque = self.fast_rig.torque_for_arm_acceleration(x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


class FastTrajectorySwingUp(_FastLaw, TrajectorySwingUp):
    """TrajectorySwingUp (serial rig) tracking on floats: the plan's references and gains as
    Python lists, the settle law and the arm torque compiled."""

    @classmethod
    def from_law(cls, law: TrajectorySwingUp) -> 'FastTrajectorySwingUp':
        fast = super().from_law(law)
        fast.settle_law = FastEnergyShapingSwingUp.from_law(law.settle_law)
        fast._lists_of = None
        return fast

    def _plan_lists(self) -> tuple[list, list, list, list]:
        """Gains, reference states, reference inputs and the final gain as lists."""
        if self._lists_of is not self.lqr:
            self._lists = (self.lqr.gains.tolist(), self.x_ref.tolist(), self.u_ref.tolist(),
                           self.lqr.final_gain.tolist())
            self._lists_of = self.lqr
        return self._lists

    def at_hanging_rest(self, x: Array) -> bool:
        p = self.params
        xs = np.asarray(x, dtype=float).tolist()
        near = all(abs(wrap_float(v - math.pi)) < math.radians(p.rest_deg) for v in xs[1:3])
        return near and all(abs(v) < p.rest_rate for v in xs[3:])

    def desired_arm_acceleration(self, x: Array) -> float:
        if self.settling(x):
            return self.previous
        gains, x_ref, u_ref, final_gain = self._plan_lists()
        xs = np.asarray(x, dtype=float).tolist()
        k = self.step
        if k < len(gains):
            gain, ref, u_ff, u_prev_ref = gains[k], x_ref[k], u_ref[k + 1], u_ref[k]
        else:  # past the plan: hold upright with the final gain until the LQR catches
            gain, ref, u_ff, u_prev_ref = final_gain, [0.0] * 6, 0.0, 0.0
        error = [xs[i] - ref[i] for i in range(6)]
        error[0] = xs[0] - (ref[0] + self.arm_offset)
        error[1], error[2] = wrap_float(error[1]), wrap_float(error[2])
        if max(abs(error[1]), abs(error[2])) > math.radians(self.params.abort_deg):
            self.phase = 'settle'
            return self.desired_arm_acceleration(x)
        self.step += 1
        error.append(self.previous - u_prev_ref)
        self.previous = u_ff - sum(g * e for g, e in zip(gain, error))
        return self.previous

    def command(self, x: Array) -> float:
        torque = self.fast_rig.torque_for_arm_acceleration(x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


class FastSwitchingController(SwitchingController):
    """SwitchingController whose per-sample law runs on floats (same commands and modes)."""

    @classmethod
    def from_controller(cls, controller: SwitchingController) -> 'FastSwitchingController':
        """Take over ``controller`` (its state, gains and swing-up law)."""
        fast = cls.__new__(cls)
        fast.__dict__.update(controller.__dict__)
        fast._take_fast_forms()
        return fast

    def _take_fast_forms(self) -> None:
        """The compiled swing-up and the float copies of targets and gains."""
        if type(self.swing_up) is PflEnergySwingUp:
            self.swing_up = FastPflEnergySwingUp.from_law(self.swing_up)
        elif type(self.swing_up) is EnergyShapingSwingUp:
            self.swing_up = FastEnergyShapingSwingUp.from_law(self.swing_up)
        elif type(self.swing_up) is TrajectorySwingUp:
            self.swing_up = FastTrajectorySwingUp.from_law(self.swing_up)
        elif type(self.swing_up) is PlannedSwingUp and \
                type(self.swing_up.fallback) is PflEnergySwingUp:
            self.swing_up = self.swing_up.with_fallback(
                FastPflEnergySwingUp.from_law(self.swing_up.fallback))
        self._targets = [float(t) for t in self.target]
        self._gains = [float(k) for k in self.balance.k_state]
        # A balance law with state of its own (integral action) or a second set of gains for
        # the settled balance runs as the reference does.
        self._plain_lqr = type(self.balance) is LqrDesign and self.settled_balance is None

    def retune(self, new: SwitchingController) -> None:
        """SwitchingController.retune, then the fast forms of the new laws and gains."""
        super().retune(new)
        self._take_fast_forms()

    def update(self, x: Array, dt: float) -> float:
        x = np.asarray(x, dtype=float)
        xs = x.tolist()
        if not all(math.isfinite(v) for v in xs):
            self.fault('non-finite state')
        if self.mode in (Mode.IDLE, Mode.FAULT):
            self.previous_command = 0.0
            return 0.0
        p = self.params
        if abs(xs[0]) > p.arm_hard_limit:
            self.fault(f'arm angle {xs[0]:.2f} rad beyond hard limit')
            self.previous_command = 0.0
            return 0.0
        errors = [wrap_float(xs[i] - t) for i, t in enumerate(self._targets, 1)]
        worst = max(abs(e) for e in errors)
        n = self.n
        if self.mode == Mode.SWING_UP and \
                worst < math.radians(self.swing_up.catch_deg(p.catch_deg)) and \
                all(abs(v) < p.catch_rate_limit for v in xs[n + 1:]):
            self._switch(x)  # the catch: the reference's own bookkeeping
        elif self.mode == Mode.BALANCE and worst > math.radians(p.fall_deg):
            self.swing_up.fell()
            self._set_mode(Mode.SWING_UP)
        if self.mode == Mode.BALANCE:
            if self.observer is not None or not self._plain_lqr:
                volts = self._balance_command(x, dt)
            else:
                volts = self._balance_floats(xs, errors, dt)
        else:
            self.swing_up.observe(x)
            if self.swing_up.may_coast() and worst < math.radians(p.swing_off_deg):
                volts = 0.0
            else:
                excess = xs[0] - min(max(xs[0], -p.arm_soft_limit), p.arm_soft_limit)
                volts = self.swing_up.command(x) - p.arm_soft_gain * excess
        volts = float(min(max(volts, -self.voltage_limit), self.voltage_limit))
        self.previous_command = volts
        return volts

    def _balance_floats(self, xs: list[float], errors: list[float], dt: float) -> float:
        p = self.params
        n = self.n
        brake = p.catch_arm_deceleration * dt
        self.arm_reference_rate -= min(max(self.arm_reference_rate, -brake), brake)
        step = p.arm_return_rate * dt
        self.arm_reference += self.arm_reference_rate * dt
        self.arm_reference -= min(max(self.arm_reference, -step), step)
        error = list(xs)
        error[0] = xs[0] - self.arm_reference
        error[n] = xs[n] - self.arm_reference_rate
        error[1:n] = errors
        volts = -sum(k * e for k, e in zip(self._gains, error)) \
            - self.balance.k_delay * self.previous_lqr
        self.previous_lqr = volts
        arm_rate = error[n] + self.arm_reference_rate
        return volts + (p.friction_compensation * self.arm_friction_volts
                        * math.tanh(arm_rate / p.friction_rate_scale))
