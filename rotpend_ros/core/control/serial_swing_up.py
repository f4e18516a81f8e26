"""Swing-up of the serial double pendulum (placeholder: energy shaping of the rod pair)."""
from __future__ import annotations

from dataclasses import dataclass, field

from rotpend_ros.core.control.double_swing_up import EnergyShapingSwingUp, EnergyTerm
from rotpend_ros.core.control.swing_up import SwingUpLaw
from rotpend_ros.core.rig import Rig
from rotpend_ros.core.schema import spec


@dataclass(frozen=True)
class SerialSwingParams:
    """Serial double pendulum swing-up."""

    accel_gain: float = field(default=400.0, metadata=spec(
        'arm acceleration per unit of the shaping signal', 'rad/s^2 per J kg m^2 rad/s',
        0.0, 1e8, read_only=False))
    accel_limit: float = field(default=30.0, metadata=spec(
        'largest pumping arm acceleration', 'rad/s^2', 0.0, 1e4, read_only=False))
    arm_kp: float = field(default=2.0, metadata=spec(
        'arm centring stiffness', '1/s^2', 0.0, 1e4, read_only=False))
    arm_kd: float = field(default=2.0, metadata=spec('arm damping', '1/s', 0.0, 1e4,
                                                     read_only=False))


def make_serial_swing_up(rig: Rig, p: SerialSwingParams) -> SwingUpLaw:
    """The configured serial swing-up law."""
    return EnergyShapingSwingUp(rig, (EnergyTerm(1, 0.0),), p.accel_gain, p.accel_limit,
                                p.arm_kp, p.arm_kd)
