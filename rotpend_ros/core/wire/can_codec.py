"""CAN encoding of wire protocol v1: frame encoder and reassembling frame decoder."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from rotpend_ros.core.wire import payload
from rotpend_ros.core.wire.messages import (
    CanIds, Command, DecodeStats, Feedback, Heartbeat, Message, Status, WireConfig)

CAN_SEQ_BITS = 8


@dataclass(frozen=True)
class CanFrame:
    """A CAN frame as the codec sees it, independent of the CAN library.

    Parameters
    ----------
    can_id : int
        Arbitration identifier.
    data : bytes
        Payload; its length is the DLC of a classic data frame.
    extended, remote, fd, error : bool
        Frame kind; only standard-identifier classic data frames are accepted.
    """

    can_id: int
    data: bytes
    extended: bool = False
    remote: bool = False
    fd: bool = False
    error: bool = False


def encode_can(msg: Message, ids: CanIds = CanIds(),
               wire: WireConfig = WireConfig()) -> list[CanFrame]:
    """Encode one message as its CAN frames (several for a Feedback), carrying seq mod 256.

    Raises
    ------
    ValueError
        If a Feedback does not match ``wire``.
    """
    seq = bytes([msg.seq & 0xFF])
    if isinstance(msg, Command):
        return [CanFrame(ids.command, seq + payload.pack_command(msg))]
    if isinstance(msg, Heartbeat):
        return [CanFrame(ids.heartbeat, seq)]
    if not isinstance(msg, Feedback):
        raise TypeError(f'not a wire message: {msg!r}')
    payload.check_channels(msg, wire)
    frames = [CanFrame(ids.feedback, seq + payload.pack_status(msg))]
    per = wire.counts_per_can_frame
    for first in range(0, wire.n_channels, per):
        chunk = payload.pack_counts(msg.counts[first:first + per], wire)
        frames.append(CanFrame(ids.feedback_ext, seq + bytes([first]) + chunk))
    return frames


@dataclass
class _PendingSample:
    seq: int
    status: tuple[Status, int | None, int] | None = None
    counts: dict[int, list[int]] = field(default_factory=dict)


class CanFrameDecoder:
    """Decoder of CAN frames into messages, reassembling multi-frame Feedback samples.

    It never raises on any frame: refused frames are counted in :attr:`stats`.

    Parameters
    ----------
    ids : CanIds
        Identifiers of the four frame kinds.
    wire : WireConfig
        Channel count and counter width the device is configured with.
    """

    def __init__(self, ids: CanIds = CanIds(), wire: WireConfig = WireConfig()) -> None:
        self.ids = ids
        self.wire = wire
        self.stats = DecodeStats()
        self._pending: _PendingSample | None = None
        self._last_done: int | None = None
        self._handlers: dict[int, Callable[[bytes], Message | None]] = {
            ids.feedback: self._on_status, ids.feedback_ext: self._on_counts,
            ids.command: self._on_command, ids.heartbeat: self._on_heartbeat}

    def decode(self, frame: CanFrame) -> Message | None:
        """Take one received frame; return the message it completes, if any."""
        self.stats.frames_in += 1
        try:
            if frame.remote or frame.fd or frame.error:
                raise payload.Refused('frame_type_errors')
            if frame.extended:
                raise payload.Refused('extended_id')
            handler = self._handlers.get(frame.can_id)
            if handler is None:
                raise payload.Refused('unknown_id')
            msg = handler(bytes(frame.data))
        except payload.Refused as refused:
            self.stats.count(refused.counter)
            return None
        self.stats.frames_ok += 1
        if msg is not None:
            self.stats.messages += 1
        return msg

    @staticmethod
    def _expect_dlc(data: bytes, dlc: int) -> None:
        if len(data) != dlc:
            raise payload.Refused('dlc_errors')

    def _on_command(self, data: bytes) -> Message:
        self._expect_dlc(data, 1 + payload.COMMAND.size)
        return payload.unpack_command(data[0], data[1:])

    def _on_heartbeat(self, data: bytes) -> Message:
        self._expect_dlc(data, 1)
        return Heartbeat(data[0])

    def _on_status(self, data: bytes) -> Message | None:
        self._expect_dlc(data, 1 + payload.STATUS.size)
        status = payload.unpack_status(data[1:])
        sample = self._sample_for(data[0])
        if sample.status is not None:
            raise payload.Refused('duplicate_frames')
        sample.status = status
        return self._complete(sample)

    def _on_counts(self, data: bytes) -> Message | None:
        per = self.wire.counts_per_can_frame
        if len(data) < 2:
            raise payload.Refused('dlc_errors')
        first = data[1]
        if first % per or first >= self.wire.n_channels:
            raise payload.Refused('payload_errors')
        self._expect_dlc(data, 2 + min(per, self.wire.n_channels - first) * self.wire.count_bytes)
        counts = payload.unpack_counts(data[2:], self.wire)
        sample = self._sample_for(data[0])
        if first in sample.counts:
            raise payload.Refused('duplicate_frames')
        sample.counts[first] = counts
        return self._complete(sample)

    def _sample_for(self, seq: int) -> _PendingSample:
        """The pending sample of ``seq``; a new seq abandons an incomplete one (counted)."""
        if seq == self._last_done:
            raise payload.Refused('duplicate_frames')
        if self._pending is None or self._pending.seq != seq:
            if self._pending is not None:
                self.stats.incomplete_samples += 1
            self._pending = _PendingSample(seq)
        return self._pending

    def _complete(self, sample: _PendingSample) -> Feedback | None:
        if sample.status is None or 1 + len(sample.counts) < self.wire.can_frames_per_feedback:
            return None
        counts = [c for first in sorted(sample.counts) for c in sample.counts[first]]
        self._pending = None
        self._last_done = sample.seq
        return Feedback(sample.seq, tuple(counts), *sample.status)
