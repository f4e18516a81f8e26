"""The link's parameters, read by both ends: the host driver and the device (emulator).

Section ``driver`` of a rig config (``driver.counter_bits`` ...): the host's DriverParams
extends this class with what only the host does.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from rotpend_ros.core.schema import ConfigError, spec
from rotpend_ros.core.wire.messages import CanIds, WireConfig


@dataclass(frozen=True)
class WireParams:
    """Transport, CAN identifiers, counter width and signs, set-point meaning."""

    transport: str = field(default='serial', metadata=spec(
        'link to the device', choices=('serial', 'can')))
    port: str = field(default='', metadata=spec(
        'serial: device path (/dev/ttyUSB0, a pty) or pyserial URL (socket://host:port)'))
    baud: int = field(default=1000000, metadata=spec('serial line rate', 'baud', 1200,
                                                     100000000))
    can_interface: str = field(default='slcan', metadata=spec(
        'python-can interface (socketcan, slcan, pcan, kvaser, udp_multicast, virtual, ...)'))
    can_channel: str = field(default='', metadata=spec(
        'python-can channel: can0, a serial device for slcan, a multicast group, a name'))
    can_bitrate: int = field(default=500000, metadata=spec(
        'CAN bit rate (0: leave the interface default)', 'bit/s', 0, 8000000))
    can_id_feedback: int = field(default=0x101, metadata=spec(
        'CAN id of the feedback status frame', '', 0, 0x7FF))
    can_id_feedback_ext: int = field(default=0x102, metadata=spec(
        'CAN id of the feedback counter frames', '', 0, 0x7FF))
    can_id_command: int = field(default=0x201, metadata=spec('CAN id of Commands', '', 0, 0x7FF))
    can_id_heartbeat: int = field(default=0x202, metadata=spec(
        'CAN id of Heartbeats', '', 0, 0x7FF))
    counter_bits: int = field(default=16, metadata=spec(
        'encoder counter register width of the device', 'bits', 8, 32))
    signs: tuple[float, ...] = field(default=(), metadata=spec(
        'per channel +1 or -1: counter direction for a positive angle (empty: all +1)', '',
        -1.0, 1.0))
    setpoint_mode: str = field(default='current', metadata=spec(
        "amplifier set-point: 'current' (mA, i = actuator.k_a V) or 'duty' (PWM, V / "
        'supply_voltage)', choices=('current', 'duty')))
    supply_voltage: float = field(default=12.0, metadata=spec(
        'duty mode: bridge supply voltage, duty = V / supply_voltage', 'V', 0.1, 1000.0))

    def wire(self, n_channels: int) -> WireConfig:
        """The link configuration for ``n_channels`` encoder channels."""
        return WireConfig(n_channels, self.counter_bits)

    def can_ids(self) -> CanIds:
        """The configured CAN identifiers (ConfigError if they collide)."""
        try:
            return CanIds(self.can_id_feedback, self.can_id_feedback_ext, self.can_id_command,
                          self.can_id_heartbeat)
        except ValueError as err:
            raise ConfigError(f"parameters 'driver.can_id_*': {err}") from err

    def channel_signs(self, n: int) -> list[int]:
        """Per-channel counter direction, +1 or -1 (ConfigError otherwise)."""
        signs = list(self.signs) or [1.0] * n
        check_length('driver.signs', signs, n)
        if any(s not in (1.0, -1.0) for s in signs):
            raise ConfigError(f"parameter 'driver.signs': every entry must be +1 or -1, "
                              f'got {signs}')
        return [int(s) for s in signs]


def check_length(key: str, values: list[float], n: int) -> None:
    """ConfigError naming ``key`` unless ``values`` has one entry per joint."""
    if len(values) != n:
        raise ConfigError(f'parameter {key!r}: needs {n} values (one per joint), '
                          f'got {len(values)}')
