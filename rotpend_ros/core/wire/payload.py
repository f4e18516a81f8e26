"""Payload pieces shared by the serial and CAN encodings (layouts in the package docstring)."""
from __future__ import annotations

import struct

from rotpend_ros.core.wire.messages import (
    Command, DUTY_FULL_SCALE, Feedback, FEEDBACK_STATUS_BYTES, SetpointMode, Status, WireConfig)

STATUS = struct.Struct('<BhI')  # status bits, current_ma, timestamp_us
COMMAND = struct.Struct('<Bh')  # flags, setpoint
assert STATUS.size == FEEDBACK_STATUS_BYTES

_CURRENT_VALID = 0x10
_STATUS_RESERVED = 0xE0
_CMD_ENABLE = 0x01
_CMD_DUTY = 0x02
_CMD_RESERVED = 0xFC


class Refused(Exception):
    """A received frame is refused; ``counter`` names the DecodeStats field to increment."""

    def __init__(self, counter: str) -> None:
        super().__init__(counter)
        self.counter = counter


def pack_status(fb: Feedback) -> bytes:
    """Status bits (CURRENT_VALID added), current and timestamp of a Feedback."""
    bits = int(fb.status) | (_CURRENT_VALID if fb.current_ma is not None else 0)
    return STATUS.pack(bits, fb.current_ma or 0, fb.timestamp_us)


def unpack_status(data: bytes) -> tuple[Status, int | None, int]:
    """Inverse of :func:`pack_status`; refuses reserved bits and a current without its flag."""
    bits, current, stamp = STATUS.unpack(data)
    if bits & _STATUS_RESERVED or (not bits & _CURRENT_VALID and current != 0):
        raise Refused('payload_errors')
    return Status(bits & 0x0F), (current if bits & _CURRENT_VALID else None), stamp


def check_channels(fb: Feedback, wire: WireConfig) -> None:
    """Raise ValueError unless the Feedback has the configured channel count."""
    if len(fb.counts) != wire.n_channels:
        raise ValueError(f'Feedback has {len(fb.counts)} channels, wire has {wire.n_channels}')


def pack_counts(counts: tuple[int, ...], wire: WireConfig) -> bytes:
    """Counter values in B bytes each; raises ValueError for a value beyond the counter width."""
    if any(c >> wire.counter_bits for c in counts):
        raise ValueError(f'counts {counts} exceed the {wire.counter_bits}-bit counter')
    return b''.join(c.to_bytes(wire.count_bytes, 'little') for c in counts)


def unpack_counts(data: bytes, wire: WireConfig) -> list[int]:
    """Inverse of :func:`pack_counts`; refuses a value beyond the counter width."""
    size = wire.count_bytes
    counts = [int.from_bytes(data[i:i + size], 'little') for i in range(0, len(data), size)]
    if any(c >> wire.counter_bits for c in counts):
        raise Refused('payload_errors')
    return counts


def pack_command(cmd: Command) -> bytes:
    """Flags and set-point of a Command."""
    duty = cmd.mode is SetpointMode.DUTY_Q15
    flags = (_CMD_ENABLE if cmd.enable else 0) | (_CMD_DUTY if duty else 0)
    return COMMAND.pack(flags, cmd.setpoint)


def unpack_command(seq: int, data: bytes) -> Command:
    """Inverse of :func:`pack_command`; refuses reserved bits and a duty of -32768."""
    flags, setpoint = COMMAND.unpack(data)
    mode = SetpointMode.DUTY_Q15 if flags & _CMD_DUTY else SetpointMode.CURRENT_MA
    if flags & _CMD_RESERVED or (mode is SetpointMode.DUTY_Q15 and setpoint < -DUTY_FULL_SCALE):
        raise Refused('payload_errors')
    return Command(seq, bool(flags & _CMD_ENABLE), setpoint, mode)
