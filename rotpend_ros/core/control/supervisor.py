"""Mode supervisor: swing-up, coast, catch with LQR, fall detection, arm limits, faults.

Modes follow the contract's controller/mode topic: idle, swing_up, balance, fault.
"""
from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rotpend_ros.core.control.lqr import LqrDesign
from rotpend_ros.core.control.observer import BalanceObserver
from rotpend_ros.core.control.swing_up import SwingUpLaw
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.schema import spec
from rotpend_ros.core.wrapping import wrap_angle

if TYPE_CHECKING:
    from rotpend_ros.core.control.integral_lqr import IntegralLqr


class Mode(str, enum.Enum):
    """controller/mode values."""

    IDLE = 'idle'
    SWING_UP = 'swing_up'
    BALANCE = 'balance'
    FAULT = 'fault'


@dataclass(frozen=True)
class SupervisorParams:
    """Switching thresholds and arm limits (paper 001: swing-up off at 25 deg, catch at 20)."""

    swing_off_deg: float = field(default=25.0, metadata=spec(
        'swing-up stops (coast) when every pendulum is this close to its target', 'deg',
        0.0, 180.0, read_only=False))
    catch_deg: float = field(default=20.0, metadata=spec(
        'balance starts when every pendulum is this close to its target', 'deg', 0.0, 90.0,
        read_only=False))
    fall_deg: float = field(default=30.0, metadata=spec(
        'balance gives up (back to swing-up) beyond this error', 'deg', 0.0, 180.0,
        read_only=False))
    catch_rate_limit: float = field(default=100.0, metadata=spec(
        'balance starts only if every pendulum rate is below this', 'rad/s', 0.0, 1000.0,
        read_only=False))
    arm_soft_limit: float = field(default=3.0, metadata=spec(
        'arm angle beyond which swing-up is pushed back toward zero', 'rad', 0.0, 100.0,
        read_only=False))
    arm_soft_gain: float = field(default=20.0, metadata=spec(
        'swing-up push-back per radian beyond the soft limit', 'V/rad', 0.0, 1000.0,
        read_only=False))
    arm_hard_limit: float = field(default=12.0, metadata=spec(
        'arm angle beyond which the controller faults (zero output, latched)', 'rad',
        0.0, 1000.0, read_only=False))
    arm_return_rate: float = field(default=0.5, metadata=spec(
        'in balance the arm reference ramps back to 0 at this rate', 'rad/s', 0.0, 100.0,
        read_only=False))
    catch_arm_deceleration: float = field(default=0.0, metadata=spec(
        'at the catch the arm reference keeps the arm\'s velocity and brakes it to rest at '
        'this rate, so the LQR does not spend the voltage limit stopping a fast arm at once '
        '(0: reference at rest from the catch on)', 'rad/s^2', 0.0, 1e4, read_only=False))
    friction_compensation: float = field(default=1.0, metadata=spec(
        'fraction of the model arm Coulomb friction fed forward in balance', '', 0.0, 2.0,
        read_only=False))
    observer: bool = field(default=False, metadata=spec(
        'balance on Kalman-filtered states instead of the published velocities',
        read_only=False))
    observer_input_noise: float = field(default=0.5, metadata=spec(
        'Kalman filter: assumed input disturbance (higher trusts the encoders more)', 'V',
        1e-6, 1e3, read_only=False))
    observer_coordinates: str = field(default='reference', metadata=spec(
        "'reference': the Kalman filter runs on the errors from the moving arm reference and "
        "predicts with the unsaturated LQR command; 'absolute': it runs on the measured "
        'states (arm from its zero, pendulum errors), predicts with the command actually '
        'sent (saturated, less the friction feed-forward) and the friction feed-forward uses '
        'its arm rate', choices=('reference', 'absolute'), read_only=False))
    observer_engage_deg: float = field(default=0.0, metadata=spec(
        "observer_coordinates 'absolute': after a catch the LQR acts on the measured states "
        '(fast, noisy) until every pendulum is this close to its target, then on the Kalman '
        'estimate, which runs from the catch on (0: the estimate from the catch on)', 'deg',
        0.0, 90.0, read_only=False))
    settled_after_s: float = field(default=1.0, metadata=spec(
        'with controller.settled_q_weights: the balance switches to them once every pendulum '
        'has stayed within settled_deg of its target this long after a catch', 's', 0.0,
        1e4, read_only=False))
    settled_deg: float = field(default=2.0, metadata=spec(
        'see settled_after_s', 'deg', 0.0, 90.0, read_only=False))
    settled_blend_s: float = field(default=0.0, metadata=spec(
        'from the switch to controller.settled_q_weights the gains go linearly from the '
        "catch's to the settled design's over this time (0: at once)", 's', 0.0, 1e4,
        read_only=False))
    settled_return_rate: float = field(default=0.1, metadata=spec(
        'from the switch to controller.settled_q_weights the arm reference starts at the arm '
        'and ramps to zero at this rate (a stiffer arm asked to jump leans the pendulum)',
        'rad/s', 0.0, 100.0, read_only=False))
    friction_rate_scale: float = field(default=0.05, metadata=spec(
        'arm rate at which friction compensation reaches 76 % (tanh scale)', 'rad/s',
        1e-4, 100.0, read_only=False))


class SwitchingController:
    """Swing-up / balance switching for any rig, one call per sample.

    Parameters
    ----------
    balance : LqrDesign
        Balance gains about ``target`` (rad, pendulum positions).
    swing_up : SwingUpLaw
        Swing-up law used outside the coast region.
    target : array
        Pendulum positions of the balance equilibrium (rad), e.g. [0] or [0, pi].
    voltage_limit : float
        Output saturation, V.
    arm_friction_volts : float
        Command that balances the model's arm Coulomb friction, V.  Without this feed-forward
        the LQR's arm stiffness cannot overcome stiction near the reference and the arm
        settles into a stick-slip limit cycle.
    """

    def __init__(self, balance: LqrDesign, swing_up: SwingUpLaw, target: Array,
                 voltage_limit: float, params: SupervisorParams,
                 arm_friction_volts: float = 0.0,
                 observer: BalanceObserver | None = None,
                 settled_balance: LqrDesign | None = None) -> None:
        self.balance = balance
        self.settled_balance = settled_balance
        self.settled_samples = 0
        self.settled = False
        self.blend_samples = 0
        self.observer = observer
        self.arm_friction_volts = arm_friction_volts
        self.swing_up = swing_up
        self.swing_up.prepare(balance.dt)
        self.target = np.asarray(target, dtype=float)
        self.voltage_limit = voltage_limit
        self.params = params
        self.n = len(self.target) + 1
        self.mode = Mode.IDLE
        self.fault_reason = ''
        self.arm_reference = 0.0
        self.arm_reference_rate = 0.0
        self.previous_command = 0.0
        self.previous_lqr = 0.0
        self.mode_changes = 0
        self._observer_needs_reset = False
        self.observer_engaged = False

    def retune(self, new: 'SwitchingController') -> None:
        """Take ``new``'s gains, laws and limits (a controller built from changed parameters)
        and keep this controller's running state: mode, fault, arm reference, the previous
        commands (the delay compensation feeds back ``previous_lqr``), the observer's estimate
        and the mode-change count.  A gain change in balance so steps the command only by what
        the new gains imply."""
        self.balance, self.swing_up, self.target = new.balance, new.swing_up, new.target
        self.settled_balance = new.settled_balance
        self.voltage_limit, self.params = new.voltage_limit, new.params
        self.arm_friction_volts, self.n = new.arm_friction_volts, new.n
        if new.observer is not None and self.observer is not None:
            new.observer.take_state(self.observer)
        elif new.observer is not None and self.mode == Mode.BALANCE:
            self._observer_needs_reset = True  # from the next sample's measurement
        self.observer = new.observer

    # --- mode control -------------------------------------------------------------------
    def enable(self, on: bool) -> None:
        """Enable (start in swing-up; clears a fault) or disable (idle, zero output)."""
        self._set_mode(Mode.SWING_UP if on else Mode.IDLE)
        self.swing_up.forget()
        self.swing_up.reset()
        self.fault_reason = ''
        self.previous_command = 0.0

    def fault(self, reason: str) -> None:
        """Latch a fault: zero output until re-enabled."""
        self.fault_reason = reason
        self._set_mode(Mode.FAULT)

    def _set_mode(self, mode: Mode) -> None:
        if mode != self.mode:
            self.mode_changes += 1
            if mode == Mode.SWING_UP:
                self.swing_up.reset()  # a law with a time base starts its attempt over
        self.mode = mode

    # --- the per-sample law ----------------------------------------------------------------
    def missed(self, samples: int) -> None:
        """``samples`` samples went by unseen (a host stall: the sample stamps say so) while
        the plant held the last command: in balance the observer predicts through them from
        that command and the arm reference moves on by their time; in swing-up a tracked plan
        moves on by them."""
        if samples <= 0:
            return
        if self.mode == Mode.SWING_UP:
            self.swing_up.missed(samples)
        if self.mode != Mode.BALANCE:
            return
        dt = self.balance.dt
        samples = min(samples, int(round(1.0 / dt)))  # beyond a second nothing is held anyway
        if self.observer is not None and not self._observer_needs_reset:
            self.observer.coast(samples)
        for _ in range(samples):
            brake = self.params.catch_arm_deceleration * dt
            self.arm_reference_rate -= min(max(self.arm_reference_rate, -brake), brake)
            self.arm_reference += self.arm_reference_rate * dt

    def pendulum_errors(self, x: Array) -> Array:
        """Wrapped pendulum angle errors from the target (rad)."""
        return wrap_angle(x[1:self.n] - self.target)

    def update(self, x: Array, dt: float) -> float:
        """Command (V, saturated) for measured state ``x``; ``dt`` is the sample period (s)."""
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            self.fault('non-finite state')
        if self.mode in (Mode.IDLE, Mode.FAULT):
            self.previous_command = 0.0
            return 0.0
        if abs(x[0]) > self.params.arm_hard_limit:
            self.fault(f'arm angle {x[0]:.2f} rad beyond hard limit')
            self.previous_command = 0.0
            return 0.0
        self._switch(x)
        if self.mode == Mode.BALANCE:
            volts = self._balance_command(x, dt)
        else:
            volts = self._swing_command(x)
        volts = float(np.clip(volts, -self.voltage_limit, self.voltage_limit))
        self.previous_command = volts
        return volts

    def _switch(self, x: Array) -> None:
        worst = float(np.max(np.abs(self.pendulum_errors(x))))
        rates = np.abs(x[self.n + 1:])
        catch = math.radians(self.swing_up.catch_deg(self.params.catch_deg))
        if self.mode == Mode.SWING_UP and worst < catch and \
                np.all(rates < self.params.catch_rate_limit):
            self._set_mode(Mode.BALANCE)
            self.arm_reference = float(x[0])
            self.arm_reference_rate = float(x[self.n]) if self.params.catch_arm_deceleration \
                else 0.0
            # The last swing-up command is still in force over the next interval.
            self.previous_lqr = self.previous_command
            self.settled_samples, self.settled = 0, False
            if hasattr(self.balance, 'reset'):  # a law with state (integral action) restarts
                self.balance.reset()
            if self.observer is not None:
                start = self._error(x)
                self.observer_engaged = self.params.observer_engage_deg <= 0.0
                if self.params.observer_coordinates == 'absolute':
                    start[0], start[self.n] = x[0], x[self.n]
                self.observer.reset(start, self.previous_command)
        elif self.mode == Mode.BALANCE and worst > math.radians(self.params.fall_deg):
            self.swing_up.fell()
            self._set_mode(Mode.SWING_UP)

    def _error(self, x: Array) -> Array:
        error = x.copy()
        error[0] = x[0] - self.arm_reference
        error[self.n] = x[self.n] - self.arm_reference_rate
        error[1:self.n] = self.pendulum_errors(x)
        return error

    def _balance_law_for(self, x: Array, dt: float) -> 'LqrDesign | IntegralLqr':
        """The balance gains for this sample (advancing the settling count): the catch's, or
        once settled (every pendulum within settled_deg for settled_after_s) the settled
        design's, latched until the next catch; with ``settled_blend_s`` > 0 the gains go
        from the catch's to the settled design's linearly over that time (a stiffer arm
        switched in at once stopped an arm still moving and leaned an off-model plant's
        pendulum by 2.3 deg, beyond the 2 deg hold)."""
        if self.settled_balance is None:
            return self.balance
        if self.settled:
            return self._blended(dt)
        inside = float(np.max(np.abs(self.pendulum_errors(x)))) < math.radians(
            self.params.settled_deg)
        self.settled_samples = self.settled_samples + 1 if inside else 0
        if self.settled_samples * dt < self.params.settled_after_s:
            return self.balance
        self.settled = True
        # The switch: the arm reference from where the arm is, ramped at its own rate.
        self.arm_reference, self.arm_reference_rate = float(x[0]), 0.0
        self.blend_samples = 0
        return self._blended(dt)

    def _blended(self, dt: float) -> 'LqrDesign | IntegralLqr':
        """The settled design, or while blending a convex mix of its gains and the catch's."""
        blend = self.params.settled_blend_s
        settled = self.settled_balance
        if blend <= 0.0 or not isinstance(settled, LqrDesign) or \
                not isinstance(self.balance, LqrDesign):
            return settled
        self.blend_samples += 1
        s = min(1.0, self.blend_samples * dt / blend)
        if s >= 1.0:
            return settled
        catch = self.balance
        return dataclasses.replace(settled,
                                   k_state=(1.0 - s) * catch.k_state + s * settled.k_state,
                                   k_delay=(1.0 - s) * catch.k_delay + s * settled.k_delay)

    def _balance_command(self, x: Array, dt: float) -> float:
        law = self._balance_law_for(x, dt)
        brake = self.params.catch_arm_deceleration * dt
        self.arm_reference_rate -= float(np.clip(self.arm_reference_rate, -brake, brake))
        step = (self.params.settled_return_rate if self.settled
                else self.params.arm_return_rate) * dt
        self.arm_reference += self.arm_reference_rate * dt
        self.arm_reference -= float(np.clip(self.arm_reference, -step, step))
        if self.observer is not None and self.params.observer_coordinates == 'absolute':
            return self._absolute_observer_command(x, self.observer, law)
        error = self._error(x)
        if self.observer is not None and self._observer_needs_reset:
            self.observer.reset(error, self.previous_lqr)
            self._observer_needs_reset = False
        if self.observer is not None:
            error = self.observer.correct(error[:self.n])
        volts = law.command(error, self.previous_lqr)
        self.previous_lqr = volts
        if self.observer is not None:
            self.observer.predict(error, volts)
        # Friction feed-forward cancels friction, so the observer's linear model sees
        # only the LQR part of the command.
        arm_rate = error[self.n] + self.arm_reference_rate
        return volts + (self.params.friction_compensation * self.arm_friction_volts
                        * math.tanh(arm_rate / self.params.friction_rate_scale))

    def _absolute_observer_command(self, x: Array, observer: BalanceObserver,
                                   law: 'LqrDesign | IntegralLqr') -> float:
        measured = x.copy()
        measured[1:self.n] = self.pendulum_errors(x)
        estimate = observer.correct(measured[:self.n])
        if not self.observer_engaged and float(np.max(np.abs(measured[1:self.n]))) < \
                math.radians(self.params.observer_engage_deg):
            self.observer_engaged = True
        state = estimate if self.observer_engaged else measured
        error = state.copy()
        error[0] -= self.arm_reference
        error[self.n] -= self.arm_reference_rate
        feed_forward = (self.params.friction_compensation * self.arm_friction_volts
                        * math.tanh(state[self.n] / self.params.friction_rate_scale))
        volts = float(np.clip(law.command(error, self.previous_lqr) + feed_forward,
                              -self.voltage_limit, self.voltage_limit))
        # What the linear model sees over the coming interval: the command sent, less the
        # part that cancels friction.
        self.previous_lqr = volts - feed_forward
        observer.predict(estimate, self.previous_lqr)
        return volts

    def _swing_command(self, x: Array) -> float:
        self.swing_up.observe(x)
        worst = float(np.max(np.abs(self.pendulum_errors(x))))
        if self.swing_up.may_coast() and worst < math.radians(self.params.swing_off_deg):
            return 0.0  # coast into the catch region (paper 001's 5 deg dead band)
        excess = x[0] - np.clip(x[0], -self.params.arm_soft_limit, self.params.arm_soft_limit)
        return self.swing_up.command(x) - self.params.arm_soft_gain * excess
