"""Typed messages of wire protocol v1, the link configuration and the decoder counters."""
from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import Union

PROTOCOL_VERSION = 1
DUTY_FULL_SCALE = 32767
FEEDBACK_STATUS_BYTES = 7  # status u8, current_ma i16, timestamp_us u32
CAN_COUNTS_BYTES = 6  # counter bytes of a feedback_ext frame, after seq and first
I16_RANGE = (-32768, 32767)
U32_MAX = (1 << 32) - 1


class Status(enum.IntFlag):
    """Device status bits of a Feedback (wire bits 0-3)."""

    ENABLED = 0x01
    AMP_FAULT = 0x02
    OVER_CURRENT = 0x04
    WATCHDOG = 0x08


class SetpointMode(enum.IntEnum):
    """What a Command's set-point means: motor current in mA or PWM duty in Q15."""

    CURRENT_MA = 0
    DUTY_Q15 = 1


def check_int(name: str, value: int, lo: int, hi: int) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is an int (not bool) in [lo, hi]."""
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise ValueError(f'{name} must be an integer in [{lo}, {hi}], got {value!r}')


@dataclass(frozen=True)
class WireConfig:
    """What both ends of a link must agree on.

    Parameters
    ----------
    n_channels : int
        Encoder channels per Feedback, 2 or 3.
    counter_bits : int
        Hardware counter width W in bits, 8..32; the device sends counters modulo 2**W.
    """

    n_channels: int = 2
    counter_bits: int = 16

    def __post_init__(self) -> None:
        check_int('n_channels', self.n_channels, 2, 3)
        check_int('counter_bits', self.counter_bits, 8, 32)

    @property
    def count_bytes(self) -> int:
        """Bytes per packed counter value, B = ceil(W / 8)."""
        return (self.counter_bits + 7) // 8

    @property
    def feedback_payload_len(self) -> int:
        """Serial Feedback payload length L in bytes."""
        return FEEDBACK_STATUS_BYTES + self.n_channels * self.count_bytes

    @property
    def counts_per_can_frame(self) -> int:
        """Counters carried by one feedback_ext frame, P = floor(6 / B)."""
        return CAN_COUNTS_BYTES // self.count_bytes

    @property
    def can_frames_per_feedback(self) -> int:
        """CAN frames per Feedback sample, the status frame included."""
        per = self.counts_per_can_frame
        return 1 + (self.n_channels + per - 1) // per


@dataclass(frozen=True)
class CanIds:
    """11-bit CAN identifiers of the four frame kinds; all distinct, 0..0x7FF."""

    feedback: int = 0x101
    feedback_ext: int = 0x102
    command: int = 0x201
    heartbeat: int = 0x202

    def __post_init__(self) -> None:
        values = [getattr(self, f.name) for f in fields(self)]
        for f, value in zip(fields(self), values):
            check_int(f'CAN id {f.name}', value, 0, 0x7FF)
        if len(set(values)) != len(values):
            raise ValueError(f'CAN ids must be distinct, got {self}')


@dataclass(frozen=True)
class Feedback:
    """One device sample.

    Parameters
    ----------
    seq : int
        Sample number, u16 (decoded from CAN: its low 8 bits).
    counts : tuple of int
        Raw counter register per channel [arm, pendulum(s)], modulo 2**W.
    status : Status
        Device status bits.
    current_ma : int or None
        Measured motor current in mA (i16), None where the device has no measurement.
    timestamp_us : int
        Device clock at the sampling instant in microseconds, u32, wrapping.
    """

    seq: int
    counts: tuple[int, ...]
    status: Status = Status(0)
    current_ma: int | None = None
    timestamp_us: int = 0

    def __post_init__(self) -> None:
        check_int('seq', self.seq, 0, 0xFFFF)
        check_int('status', int(self.status), 0, 0x0F)
        object.__setattr__(self, 'status', Status(self.status))
        object.__setattr__(self, 'counts', tuple(self.counts))
        if len(self.counts) not in (2, 3):
            raise ValueError(f'counts must have 2 or 3 channels, got {self.counts!r}')
        for value in self.counts:
            check_int('count', value, 0, U32_MAX)
        if self.current_ma is not None:
            check_int('current_ma', self.current_ma, *I16_RANGE)
        check_int('timestamp_us', self.timestamp_us, 0, U32_MAX)


@dataclass(frozen=True)
class Command:
    """Amplifier command.

    Parameters
    ----------
    seq : int
        Command number, u16.
    enable : bool
        True drives the set-point; False turns the output off.
    setpoint : int
        Motor current in mA (i16) or duty in Q15 (-32767..32767), per ``mode``.
    mode : SetpointMode
        Meaning of ``setpoint``.
    """

    seq: int
    enable: bool
    setpoint: int = 0
    mode: SetpointMode = SetpointMode.CURRENT_MA

    def __post_init__(self) -> None:
        check_int('seq', self.seq, 0, 0xFFFF)
        object.__setattr__(self, 'enable', bool(self.enable))
        object.__setattr__(self, 'mode', SetpointMode(self.mode))
        lo = -DUTY_FULL_SCALE if self.mode is SetpointMode.DUTY_Q15 else I16_RANGE[0]
        check_int('setpoint', self.setpoint, lo, I16_RANGE[1])


@dataclass(frozen=True)
class Heartbeat:
    """Host liveness message for the device watchdog; ``seq`` u16."""

    seq: int

    def __post_init__(self) -> None:
        check_int('seq', self.seq, 0, 0xFFFF)


Message = Union[Feedback, Command, Heartbeat]


@dataclass
class DecodeStats:
    """Monotonic counters of one decoder.

    Serial decoders use the byte counters and the frame counters from ``frames_in`` (frames with
    a good CRC) on; CAN decoders count every frame in ``frames_in``. Every refused frame
    increments exactly one of :attr:`ERRORS`; ``incomplete_samples`` counts CAN samples dropped
    for a missing frame (their frames were accepted one by one).
    """

    bytes_in: int = 0
    bytes_accepted: int = 0
    bytes_discarded: int = 0
    frames_in: int = 0
    frames_ok: int = 0
    messages: int = 0
    sync_errors: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    version_errors: int = 0
    unknown_type: int = 0
    payload_errors: int = 0
    truncated: int = 0
    dlc_errors: int = 0
    unknown_id: int = 0
    extended_id: int = 0
    frame_type_errors: int = 0
    duplicate_frames: int = 0
    incomplete_samples: int = 0

    ERRORS = ('sync_errors', 'crc_errors', 'length_errors', 'version_errors', 'unknown_type',
              'payload_errors', 'truncated', 'dlc_errors', 'unknown_id', 'extended_id',
              'frame_type_errors', 'duplicate_frames')

    @property
    def errors(self) -> int:
        """Refused frames of every kind."""
        return sum(getattr(self, name) for name in self.ERRORS)

    def count(self, name: str) -> None:
        """Increment the counter ``name``."""
        setattr(self, name, getattr(self, name) + 1)

    def as_dict(self) -> dict[str, int]:
        """All counters by name, for diagnostics."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
