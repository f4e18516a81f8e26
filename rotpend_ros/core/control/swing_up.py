"""Swing-up laws: bring a pendulum from hanging to the catch region of the balance controller."""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, make_dataclass
from typing import Any

import numpy as np

from rotpend_ros.core.plants.base import Array, Plant
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.schema import spec
from rotpend_ros.core.wrapping import wrap_angle


def arm_acceleration_gains(accel_gain: float, accel_limit: float, arm_kp: float,
                           arm_kd: float, signal: str, unit: str, gain_high: float = 1e8,
                           context: str = '', prefix: str = '') -> type:
    """The schema dataclass of a swing-up law's arm-acceleration gains (base class of every
    swing-up section): ``th0_dd* = sat(accel_gain * signal, accel_limit) - arm_kp th0 - arm_kd
    th0_dot``, with these defaults.

    Parameters
    ----------
    accel_gain, accel_limit, arm_kp, arm_kd : float
        Defaults: rad/s^2 per unit of ``signal``, rad/s^2, 1/s^2, 1/s.
    signal : str
        What the gain multiplies, for the description ('per joule of energy error').
    unit : str
        Unit of ``accel_gain``.
    gain_high : float
        Upper bound of ``accel_gain``.
    context : str
        Description prefix naming the law the gains belong to ('energy_pfl: ').
    prefix : str
        Name prefix of the two acceleration fields (``settle_``: ``settle_accel_gain``).
    """
    def rw(default: float, description: str, unit: str, high: float) -> Any:
        return field(default=default, metadata=spec(context + description, unit, 0.0, high,
                                                    read_only=False))
    return make_dataclass('ArmAccelerationGains', [
        (prefix + 'accel_gain', float, rw(accel_gain, f'arm acceleration {signal}', unit,
                                          gain_high)),
        (prefix + 'accel_limit', float, rw(accel_limit, 'largest arm acceleration of the law',
                                           'rad/s^2', 1e4)),
        ('arm_kp', float, rw(arm_kp, 'arm centring stiffness', '1/s^2', 1e4)),
        ('arm_kd', float, rw(arm_kd, 'arm damping', '1/s', 1e4)),
    ], frozen=True)


def sign_nonzero(value: float) -> float:
    """sign() that is +1 at 0, so swing-up starts from exact rest instead of waiting forever."""
    return 1.0 if value >= 0.0 else -1.0


class SwingUpLaw(ABC):
    """A swing-up command (V) from the measured state."""

    @abstractmethod
    def command(self, x: Array) -> float:
        """Unsaturated command in volts."""

    def prepare(self, dt: float) -> None:
        """Called once by the supervisor with the control sample period (s) before use.

        Laws with a time base (a planned trajectory) precompute here; memoryless laws ignore it.
        """

    def warm_up(self) -> None:
        """Called by a node before its first sample: do now what would otherwise stall a
        sample (a law that plans: make the plan).  Default: nothing to do."""

    def reset(self) -> None:
        """Called by the supervisor each time swing-up (re)starts; stateless laws ignore it."""

    def observe(self, x: Array) -> None:
        """Called on every swing-up sample, coasting included (laws that learn look here)."""

    def fell(self) -> None:
        """Called when a catch was lost (balance fell back to swing-up)."""

    def missed(self, samples: int) -> None:
        """Called when ``samples`` samples went by unseen (a host stall) during swing-up: a
        law with a time base moves on by them (default: nothing to move)."""

    def forget(self) -> None:
        """Called on enable: drop what earlier attempts learnt (default: nothing to drop)."""

    def may_coast(self) -> bool:
        """Whether the supervisor may coast (zero command) inside ``swing_off_deg`` this
        sample; a law that steers all the way into the target (a tracked plan) says no."""
        return True

    def catch_deg(self, configured: float) -> float:
        """The catch region in force this sample, deg: ``configured`` (controller.catch_deg),
        or the law's own while it steers into the target itself."""
        return configured


class EnergySwingUp(SwingUpLaw):
    """Astrom-Furuta energy control, paper 001 eq 22: V = K (E - E0) sign(a_dot cos a).

    E is the pendulum energy from the plant (zero upright at rest), so the law pumps energy
    until the pendulum would coast to upright; a small positive E0 makes up for arm friction.
    Near upright a positive arm torque accelerates the pendulum negatively (contract sign), so
    dE/dt ~ -c2 cos(a) a_dot th_ddot and this sign choice drives E toward E0.
    """

    def __init__(self, plant: Plant, gain: float, energy_offset: float, index: int = 1) -> None:
        self.plant = plant
        self.gain = gain
        self.energy_offset = energy_offset
        self.index = index

    def energy_error(self, x: Array) -> float:
        """E - E0, J."""
        return self.plant.pendulum_energy(x, self.index) - self.energy_offset

    def command(self, x: Array) -> float:
        n = self.plant.n_dof
        angle, rate = x[self.index], x[n + self.index]
        return self.gain * self.energy_error(x) * sign_nonzero(rate * np.cos(angle))


class EnergyTargetAdapter:
    """An energy target E0 (J) adapted at the pendulum's turning points, both ways.

    A turning point in the upper half but farther than ``miss_angle`` (rad) from upright raises
    E0 by ``step``; a pass over the top in swing-up (not caught, or too fast to catch) or a
    lost catch (:meth:`fell`) lowers it by the same step (``fall_factor`` steps); E0 stays
    within ``limit`` of ``nominal``.  ``step`` 0: E0 stays ``nominal``.

    ``hysteresis`` 0 finds turning points as sign changes of the measured rate between
    consecutive samples; a differenced noisy encoder fakes many of those wherever the rate is
    slow (2 counts of noise: rate noise of a few rad/s, E0 driven to its limit within 50 ms).
    ``hysteresis`` > 0 (rad) finds them on the angle instead: the closest approach to upright
    counts once the angle has moved ``hysteresis`` away from it, and a pass over the top once
    the angle has crossed from beyond ``hysteresis`` on one side to beyond it on the other.
    """

    def __init__(self, nominal: float, step: float, limit: float, miss_angle: float,
                 hysteresis: float = 0.0, fall_factor: float = 1.0) -> None:
        self.nominal, self.step, self.limit, self.miss_angle = nominal, step, limit, miss_angle
        self.hysteresis, self.fall_factor = hysteresis, fall_factor
        self.value = nominal
        self.reset()

    def reset(self) -> None:
        """A new swing-up: no turning point seen yet."""
        self._last_rate = 0.0
        self._last_error = math.pi
        # Whatever the pendulum does first (rising from rest, falling from a lost catch) is no
        # approach that ended short: start as receding, from the first sample's distance.
        self._approaching = False
        self._extreme: float | None = None  # closest |error| approaching, farthest receding
        self._side = 0  # side of upright last seen beyond the hysteresis

    def forget(self) -> None:
        """Back to the nominal target (on enable)."""
        self.value = self.nominal

    def shift(self, step: float) -> None:
        """Move E0 by ``step`` J, within ``limit`` of nominal."""
        self.value = min(max(self.value + step, self.nominal - self.limit),
                         self.nominal + self.limit)

    def fell(self) -> None:
        """A lost catch: an approach too fast for the balance controller (too slow a one never
        enters the catch region), the verdict of a pass over the top, ``fall_factor`` times."""
        self.shift(-self.fall_factor * self.step)

    def observe(self, error: float, rate: float) -> None:
        """One swing-up sample: the pendulum's angle from upright (rad, wrapped) and rate."""
        if self.step <= 0.0:
            return
        if self.hysteresis > 0.0:
            self._observe_angle(error)
            return
        if rate * self._last_rate < 0.0 and self.miss_angle < abs(error) < 0.5 * math.pi:
            self.shift(self.step)  # turned back short of the catch region
        if error * self._last_error < 0.0 and abs(error) < 0.5 * math.pi:
            self.shift(-self.step)  # went over the top without a catch
        self._last_rate, self._last_error = rate, error

    def _observe_angle(self, error: float) -> None:
        distance, h = abs(error), self.hysteresis
        if self._extreme is None:
            self._extreme = distance
        if self._approaching:
            if distance < self._extreme:
                self._extreme = distance
            elif distance > self._extreme + h:
                if self.miss_angle < self._extreme < 0.5 * math.pi:
                    self.shift(self.step)  # turned back short of the catch region
                self._approaching, self._extreme = False, distance
        elif distance > self._extreme:
            self._extreme = distance
        elif distance < self._extreme - h:
            self._approaching, self._extreme = True, distance
        if distance > h and distance < 0.5 * math.pi:
            side = 1 if error > 0.0 else -1
            if side == -self._side:
                self.shift(-self.step)  # went over the top without a catch
            self._side = side
        elif distance >= 0.5 * math.pi:
            self._side = 0


class PflEnergySwingUp(SwingUpLaw):
    """Energy pumping through collocated partial feedback linearisation (Spong 1995).

    The desired arm acceleration is Astrom-Furuta's energy law plus a PD that keeps the arm
    near zero:  th_dd* = sat(k (E - E0) sign(a_dot cos a), a_max) - kp th - kd th_dot.
    The torque that realises th_dd* exactly follows from the manipulator equations: eliminate
    the unactuated accelerations with rows 1..n-1 of M qdd = S tau - h, then read tau off row 0.
    Regulating the arm's acceleration (not the voltage) keeps the arm from spinning up, whose
    centrifugal push would otherwise keep the pendulum from reaching the top.

    With a model whose pendulum's natural frequency is off, the energy estimate is biased
    along the swing (exact only where the pendulum is at rest), so the law can settle on a
    swing that stops short of the top or one that arrives too fast for the catch.  Turning
    points are where the estimate is exact, so they drive the adaptation of E0 both ways
    (:class:`EnergyTargetAdapter`: ``adapt_step`` per verdict, within ``adapt_max`` of the
    configured value).  A nominal plant is caught on its first approach and never adapts.
    """

    def __init__(self, rig: Rig, index: int, accel_gain: float, accel_limit: float,
                 energy_offset: float, arm_kp: float, arm_kd: float,
                 adapt_step: float = 0.0, adapt_max: float = 0.0,
                 miss_angle: float = math.radians(20.0), hysteresis: float = 0.0,
                 fall_factor: float = 1.0) -> None:
        self.rig = rig
        self.index = index
        self.accel_gain = accel_gain
        self.accel_limit = accel_limit
        self.arm_kp = arm_kp
        self.arm_kd = arm_kd
        self.adapter = EnergyTargetAdapter(energy_offset, adapt_step, adapt_max, miss_angle,
                                           hysteresis, fall_factor)

    @property
    def energy_offset(self) -> float:
        """The current energy target E0, J (adapted)."""
        return self.adapter.value

    def reset(self) -> None:
        self.adapter.reset()

    def forget(self) -> None:
        self.adapter.forget()

    def fell(self) -> None:
        self.adapter.fell()

    def observe(self, x: Array) -> None:
        self.adapter.observe(float(wrap_angle(x[self.index])),
                             float(x[self.rig.n_dof + self.index]))

    def desired_arm_acceleration(self, x: Array) -> float:
        """th_dd* in rad/s^2."""
        plant = self.rig.plant
        n = plant.n_dof
        energy_error = plant.pendulum_energy(x, self.index) - self.energy_offset
        direction = sign_nonzero(x[n + self.index] * np.cos(x[self.index]))
        pump = np.clip(self.accel_gain * energy_error * direction,
                       -self.accel_limit, self.accel_limit)
        return float(pump - self.arm_kp * x[0] - self.arm_kd * x[n])

    def command(self, x: Array) -> float:
        torque = arm_torque_for_acceleration(self.rig.plant, x, self.desired_arm_acceleration(x))
        return self.rig.actuator.volts_for_torque(torque, float(x[self.rig.n_dof]))


def arm_torque_for_acceleration(plant: Plant, x: Array, arm_acceleration: float) -> float:
    """Arm torque (N m) that gives the arm ``arm_acceleration`` (rad/s^2) at state ``x``.

    With h = c + dV/dq + f, rows 1.. give M_uu qdd_u = -M_u0 th_dd - h_u, and row 0 gives
    tau = M_00 th_dd + M_0u qdd_u + h_0.
    """
    n = plant.n_dof
    q, qd = x[:n], x[n:]
    m = plant.mass_matrix(q)
    h = plant.velocity_forces(q, qd) + plant.gravity_forces(q) + plant.friction.torques(qd)
    unactuated = np.linalg.solve(m[1:, 1:], -m[1:, 0] * arm_acceleration - h[1:])
    return float(m[0, 0] * arm_acceleration + m[0, 1:] @ unactuated + h[0])


@dataclass(frozen=True)
class EnergySwingParams(arm_acceleration_gains(200.0, 30.0, 4.0, 2.0, 'per joule of energy error',
                                               'rad/s^2/J', 1e6, 'energy_pfl: ')):
    """Energy swing-up: paper 001 eq 22 in volts, or the same law on the arm acceleration."""

    law: str = field(default='energy_pfl', metadata=spec(
        "'energy_volts': V = K (E - E0) sign(a_dot cos a) (paper 001 eq 22); 'energy_pfl': "
        "the same law as arm acceleration through partial feedback linearisation; 'planned': "
        'a planned minimum-effort swing-up tracked by time-varying LQR from hanging rest, '
        'energy_pfl wherever no plan fits', choices=('energy_pfl', 'energy_volts', 'planned'),
        read_only=False))
    gain: float = field(default=60.0, metadata=spec(
        'energy_volts: swing-up gain K of eq 22', 'V/J', 0.0, 1e6, read_only=False))
    energy_offset: float = field(default=0.02, metadata=spec(
        'target pendulum energy E0 (small positive beats friction)', 'J', -10.0, 10.0,
        read_only=False))
    adapt_step: float = field(default=0.0, metadata=spec(
        'energy_pfl: E0 change after a swing that turns back in the upper half farther than '
        'adapt_miss_deg from upright (up) or passes over the top uncaught (down); 0: off',
        'J', 0.0, 10.0, read_only=False))
    adapt_max: float = field(default=0.0, metadata=spec(
        'energy_pfl: largest total E0 change either way', 'J', 0.0, 10.0, read_only=False))
    adapt_miss_deg: float = field(default=20.0, metadata=spec(
        'energy_pfl: a turning point farther than this from upright is short of the catch '
        '(set it to controller.catch_deg)', 'deg', 0.0, 90.0, read_only=False))
    adapt_hysteresis_deg: float = field(default=0.0, metadata=spec(
        'energy_pfl: find turning points and passes over the top on the pendulum angle with '
        'this hysteresis (robust to a noisy encoder); 0: on sign changes of the measured rate',
        'deg', 0.0, 45.0, read_only=False))
    adapt_fall_factor: float = field(default=1.0, metadata=spec(
        'energy_pfl: a lost catch lowers E0 by this many adapt_step', '', 0.0, 100.0,
        read_only=False))
    plan_duration: float = field(default=1.2, metadata=spec(
        'planned: swing-up time of the plan, hanging rest to upright rest', 's', 0.3, 10.0))
    plan_intervals: int = field(default=120, metadata=spec(
        'planned: collocation intervals of the plan', '', 10, 1000))
    plan_voltage: float = field(default=10.0, metadata=spec(
        'planned: largest command of the plan (below the voltage limit leaves the tracking a '
        'margin, at the cost of a longer plan)', 'V', 0.1, 1000.0))
    track_q_weights: tuple[float, ...] = field(default=(10.0, 100.0, 1.0, 1.0), metadata=spec(
        'planned: tracking LQR state weights', '', 0.0, 1e9, length=4))
    track_r_weight: float = field(default=100.0, metadata=spec(
        'planned: tracking LQR weight on the command', '1/V^2', 1e-9, 1e9))
    handover_deg: float = field(default=6.0, metadata=spec(
        'planned: while tracking, balance starts within this of upright (instead of '
        'controller.catch_deg)', 'deg', 0.0, 90.0, read_only=False))
    abort_deg: float = field(default=20.0, metadata=spec(
        'planned: pendulum tracking error beyond which energy_pfl takes over', 'deg', 1.0,
        360.0, read_only=False))
    rest_deg: float = field(default=3.0, metadata=spec(
        'planned: the plan starts only with the pendulum within this of hanging', 'deg', 0.1,
        90.0, read_only=False))
    rest_rate: float = field(default=0.3, metadata=spec(
        'planned: ... and every rate below this', 'rad/s', 0.0, 100.0, read_only=False))


def make_energy_swing_up(rig: Rig, p: EnergySwingParams, index: int = 1) -> SwingUpLaw:
    """The configured energy swing-up law for pendulum ``index`` (``planned`` is made by
    :func:`~rotpend_ros.core.control.planned_swing_up.make_furuta_swing_up`: energy_pfl)."""
    if p.law == 'energy_volts':
        return EnergySwingUp(rig.plant, p.gain, p.energy_offset, index)
    return PflEnergySwingUp(rig, index, p.accel_gain, p.accel_limit, p.energy_offset,
                            p.arm_kp, p.arm_kd, p.adapt_step, p.adapt_max,
                            math.radians(p.adapt_miss_deg),
                            math.radians(p.adapt_hysteresis_deg), p.adapt_fall_factor)
