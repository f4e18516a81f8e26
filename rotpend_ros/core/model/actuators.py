"""Actuator models: the amplifier command (V) to arm joint torque (N m).

Every plant is driven in volts on the topic; the actuator turns volts into torque given the arm
rate (back-EMF).  ``gains`` gives the slopes the linear models need.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from rotpend_ros.core.schema import spec


class Actuator(ABC):
    """Command voltage to joint torque."""

    @abstractmethod
    def current(self, volts: float, arm_rate: float) -> float:
        """Motor current (A) at command ``volts`` (V) and arm rate (rad/s)."""

    @abstractmethod
    def torque(self, volts: float, arm_rate: float) -> float:
        """Arm joint torque (N m)."""

    @abstractmethod
    def gains(self) -> tuple[float, float]:
        """Small-signal slopes (dtorque/dvolts in N m/V, dtorque/darm_rate in N m s/rad)."""

    def volts_for_torque(self, torque: float, arm_rate: float) -> float:
        """Command (V) that produces ``torque`` (N m) at ``arm_rate`` (rad/s), ignoring limits.

        Exact for both models here, whose torque is affine in volts and arm rate.
        """
        per_volt, per_rate = self.gains()
        return (torque - per_rate * arm_rate) / per_volt


@dataclass(frozen=True)
class CurrentAmplifierParams:
    """PWM servo amplifier in current (torque) mode, paper 001: i = K_A V, T = K_T i."""

    k_t: float = field(default=0.0833, metadata=spec('motor torque constant K_T', 'N m/A',
                                                     1e-6, 100.0))
    k_a: float = field(default=1.0, metadata=spec(
        'amplifier transconductance K_A (not given by paper 001: assumed)', 'A/V', 1e-6, 100.0))
    current_limit: float = field(default=10.0, metadata=spec(
        'amplifier current limit', 'A', 1e-3, 1000.0))


class CurrentAmplifier(Actuator):
    """Current-mode amplifier: the loop inside it cancels back-EMF, so torque ignores speed."""

    def __init__(self, p: CurrentAmplifierParams) -> None:
        self.params = p

    def current(self, volts: float, arm_rate: float) -> float:
        limit = self.params.current_limit
        return max(-limit, min(limit, self.params.k_a * volts))

    def torque(self, volts: float, arm_rate: float) -> float:
        return self.params.k_t * self.current(volts, arm_rate)

    def gains(self) -> tuple[float, float]:
        return self.params.k_t * self.params.k_a, 0.0


@dataclass(frozen=True)
class DcMotorParams:
    """Voltage-driven DC motor, paper 000 eq 20 with inductance neglected: V = R i + K_b w."""

    k_m: float = field(default=0.005, metadata=spec('motor torque constant K_m', 'N m/A',
                                                    1e-6, 100.0))
    k_b: float = field(default=0.001, metadata=spec('back-EMF constant K_b', 'V s/rad',
                                                    0.0, 100.0))
    resistance: float = field(default=2.0, metadata=spec('armature resistance R', 'ohm',
                                                         1e-4, 1e4))
    gear_ratio: float = field(default=1.0, metadata=spec(
        'gear ratio arm/motor (torque x ratio, back-EMF x ratio)', '', 1e-3, 1e3))


class DcMotor(Actuator):
    """tau = N K_m (V - N K_b w) / R, with the arm rate w."""

    def __init__(self, p: DcMotorParams) -> None:
        self.params = p

    def current(self, volts: float, arm_rate: float) -> float:
        p = self.params
        return (volts - p.gear_ratio * p.k_b * arm_rate) / p.resistance

    def torque(self, volts: float, arm_rate: float) -> float:
        return self.params.gear_ratio * self.params.k_m * self.current(volts, arm_rate)

    def gains(self) -> tuple[float, float]:
        p = self.params
        n = p.gear_ratio
        return n * p.k_m / p.resistance, -n * n * p.k_m * p.k_b / p.resistance


def amplifier_gains(actuator: Actuator) -> tuple[float, float] | None:
    """(k_a A/V, current limit A) of a current amplifier; None for an actuator without one
    (what the wire's current set-point needs: wire/setpoint.py)."""
    if isinstance(actuator, CurrentAmplifier):
        return actuator.params.k_a, actuator.params.current_limit
    return None
