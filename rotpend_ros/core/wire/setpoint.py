"""What a set-point means, shared by both ends: volts on the topic to mA or duty on the wire.

The host driver (set-points it sends, currents it reads) and the device emulator (set-points it
applies, currents it reports, limits) convert through these, so the units live in one place:
motor current in mA on the wire, A everywhere else.
"""
from __future__ import annotations

import math

from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.wire.messages import DUTY_FULL_SCALE, I16_RANGE, SetpointMode

#: milliamperes per ampere of a current on the wire
MA_PER_A = 1000.0


def amps_to_ma(amps: float) -> int:
    """Current (A) as the i16 mA a Feedback or a current set-point carries (rounded, clamped)."""
    return int(max(I16_RANGE[0], min(I16_RANGE[1], round(amps * MA_PER_A))))


def ma_to_amps(milliamps: float) -> float:
    """Current on the wire (mA) in A."""
    return milliamps / MA_PER_A


def current_limit_ma(limit_amps: float) -> int:
    """Largest whole-mA magnitude within a current limit of ``limit_amps`` A (i16 at most)."""
    return min(I16_RANGE[1], int(math.floor(limit_amps * MA_PER_A)))


class SetpointConverter:
    """Volts on the topic to the amplifier's set-point on the wire, and back.

    Parameters
    ----------
    mode : SetpointMode
        CURRENT_MA: set-point = k_a V in mA, clamped to the amplifier current limit; DUTY_Q15:
        set-point = V / supply_voltage in Q15.
    amps_per_volt : float
        Amplifier transconductance k_a, A/V (current mode).
    current_limit_a : float
        Amplifier current limit, A (current mode).
    supply_voltage : float
        Bridge supply voltage, V (duty mode).
    """

    def __init__(self, mode: SetpointMode, amps_per_volt: float = 1.0,
                 current_limit_a: float = 10.0, supply_voltage: float = 12.0) -> None:
        self.mode = SetpointMode(mode)
        self.amps_per_volt = amps_per_volt
        self.current_limit_a = current_limit_a
        self.supply_voltage = supply_voltage

    @classmethod
    def configured(cls, setpoint_mode: str, supply_voltage: float,
                   amplifier: tuple[float, float] | None) -> SetpointConverter:
        """The converter of ``driver.setpoint_mode`` ('current' or 'duty') for an actuator
        whose current amplifier has ``amplifier`` = (k_a A/V, current limit A), None for an
        actuator without one (ConfigError in current mode)."""
        if setpoint_mode == 'duty':
            return cls(SetpointMode.DUTY_Q15, supply_voltage=supply_voltage)
        if amplifier is None:
            raise ConfigError("parameter 'driver.setpoint_mode': 'current' needs "
                              "actuator.type 'current_amplifier'; use 'duty'")
        return cls(SetpointMode.CURRENT_MA, *amplifier)

    @property
    def limit(self) -> int:
        """Largest set-point magnitude on the wire."""
        if self.mode is SetpointMode.DUTY_Q15:
            return DUTY_FULL_SCALE
        return current_limit_ma(self.current_limit_a)

    def to_setpoint(self, volts: float) -> int:
        """Set-point for a finite command ``volts`` (V), clamped to :attr:`limit`."""
        if self.mode is SetpointMode.DUTY_Q15:
            raw = volts / self.supply_voltage * DUTY_FULL_SCALE
        else:
            raw = volts * self.amps_per_volt * MA_PER_A
        return int(max(-self.limit, min(self.limit, round(raw))))

    def to_volts(self, setpoint: int) -> float:
        """Command (V) that a set-point stands for."""
        if self.mode is SetpointMode.DUTY_Q15:
            return setpoint / DUTY_FULL_SCALE * self.supply_voltage
        return ma_to_amps(setpoint) / self.amps_per_volt
