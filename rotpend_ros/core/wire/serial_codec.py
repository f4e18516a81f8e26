"""Serial framing of wire protocol v1: encoder and resynchronising stream decoder."""
from __future__ import annotations

import binascii
import struct

from rotpend_ros.core.wire import payload
from rotpend_ros.core.wire.messages import (
    Command, DecodeStats, Feedback, Heartbeat, Message, PROTOCOL_VERSION, WireConfig)

SERIAL_SEQ_BITS = 16
SYNC = b'\xa5\x5a'
MAX_PAYLOAD = 48
SERIAL_OVERHEAD = 9  # sync 2, version, type, length, seq 2, CRC 2
TYPE_FEEDBACK = 0x01
TYPE_COMMAND = 0x02
TYPE_HEARTBEAT = 0x03

_HEADER = struct.Struct('<2sBBBH')  # sync, version, type, length, seq


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``; binascii.crc_hqx is this CRC with init 0xFFFF (C speed)."""
    return binascii.crc_hqx(data, 0xFFFF)


def encode_serial(msg: Message, wire: WireConfig = WireConfig()) -> bytes:
    """Encode one message as a complete serial frame, sync through CRC.

    Raises
    ------
    ValueError
        If a Feedback does not match ``wire`` (channel count, counter width).
    """
    if isinstance(msg, Feedback):
        payload.check_channels(msg, wire)
        kind = TYPE_FEEDBACK
        body = payload.pack_status(msg) + payload.pack_counts(msg.counts, wire)
    elif isinstance(msg, Command):
        kind, body = TYPE_COMMAND, payload.pack_command(msg)
    elif isinstance(msg, Heartbeat):
        kind, body = TYPE_HEARTBEAT, b''
    else:
        raise TypeError(f'not a wire message: {msg!r}')
    frame = _HEADER.pack(SYNC, PROTOCOL_VERSION, kind, len(body), msg.seq) + body
    return frame + crc16_ccitt_false(frame[2:]).to_bytes(2, 'little')


class SerialFrameDecoder:
    """Streaming decoder of serial frames: feed it bytes as they arrive.

    It never raises on any bytes: garbage is skipped and counted in :attr:`stats`, and it
    resynchronises on the next sync pattern after any corruption. A frame cut short is dropped
    (``truncated``) as soon as a complete good frame starts inside its claimed span and ends
    before it, so the next frame is not held back until more bytes arrive; the same rule holds
    when the enclosing frame is already complete (whatever its CRC), so the messages and every
    counter are the same however the bytes are split into reads (tested). Every byte fed ends up in
    ``bytes_accepted`` (frames with a good CRC), ``bytes_discarded`` or :attr:`pending`. A run
    of discarded bytes that no CRC or length error explains (such as a frame whose sync was
    corrupted) counts one ``sync_errors``.

    Parameters
    ----------
    wire : WireConfig
        Channel count and counter width the device is configured with.
    """

    def __init__(self, wire: WireConfig = WireConfig()) -> None:
        self.wire = wire
        self.stats = DecodeStats()
        self._buf = bytearray()
        self._in_sync = True
        self._payload_len = {TYPE_FEEDBACK: wire.feedback_payload_len,
                             TYPE_COMMAND: payload.COMMAND.size, TYPE_HEARTBEAT: 0}

    @property
    def pending(self) -> int:
        """Bytes buffered: the start of a frame not yet complete."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Message]:
        """Add received bytes; return the messages they complete, in order."""
        self.stats.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[Message] = []
        pos = 0
        while True:
            start = buf.find(SYNC, pos)
            if start < 0:
                # Keep a final 0xA5: it may be the first half of the next sync.
                keep = 1 if len(buf) > pos and buf[-1] == SYNC[0] else 0
                self._discard(len(buf) - pos - keep)
                pos = len(buf) - keep
                break
            self._discard(start - pos)
            pos = start
            if len(buf) - pos < _HEADER.size:
                break
            end = pos + SERIAL_OVERHEAD + buf[pos + 4]
            inner = None if buf[pos + 4] > MAX_PAYLOAD else _complete_frame_after(
                buf, pos, min(end, len(buf) + 1))
            if inner is not None:
                # A whole good frame starts inside this one's span and ends before it: this one
                # was cut short, whatever its own CRC, so the result does not depend on how
                # the bytes were split into reads.
                self.stats.truncated += 1
                self.stats.bytes_discarded += inner - pos
                pos = inner
                continue
            if buf[pos + 4] > MAX_PAYLOAD or (end <= len(buf) and not _crc_ok(buf, pos, end)):
                # A false sync or a corrupt frame: step one byte and hunt again.
                self.stats.count('length_errors' if buf[pos + 4] > MAX_PAYLOAD else 'crc_errors')
                self.stats.bytes_discarded += 1
                self._in_sync = False
                pos += 1
                continue
            if end > len(buf):
                break  # wait for the rest of the frame
            self._in_sync = True
            self.stats.bytes_accepted += end - pos
            msg = self._parse(bytes(buf[pos:end - 2]))
            if msg is not None:
                out.append(msg)
            pos = end
        del buf[:pos]
        return out

    def flush(self) -> None:
        """Drop a buffered partial frame (end of stream, port reopened), counted as truncated."""
        if self._buf:
            self.stats.truncated += 1
            self.stats.bytes_discarded += len(self._buf)
            self._buf.clear()
        self._in_sync = True

    def _discard(self, count: int) -> None:
        """Skip ``count`` bytes while hunting for sync; a new run of garbage is a sync error."""
        if count > 0:
            self.stats.bytes_discarded += count
            if self._in_sync:
                self.stats.sync_errors += 1
                self._in_sync = False

    def _parse(self, frame: bytes) -> Message | None:
        """Decode a frame whose CRC is good; count it and return None if it is refused."""
        self.stats.frames_in += 1
        _, version, kind, length, seq = _HEADER.unpack_from(frame)
        try:
            if version != PROTOCOL_VERSION:
                raise payload.Refused('version_errors')
            if kind not in self._payload_len:
                raise payload.Refused('unknown_type')
            if length != self._payload_len[kind]:
                raise payload.Refused('length_errors')
            msg = self._build(kind, seq, frame[_HEADER.size:])
        except payload.Refused as refused:
            self.stats.count(refused.counter)
            return None
        self.stats.frames_ok += 1
        self.stats.messages += 1
        return msg

    def _build(self, kind: int, seq: int, body: bytes) -> Message:
        if kind == TYPE_HEARTBEAT:
            return Heartbeat(seq)
        if kind == TYPE_COMMAND:
            return payload.unpack_command(seq, body)
        split = payload.STATUS.size
        status, current, stamp = payload.unpack_status(body[:split])
        counts = payload.unpack_counts(body[split:], self.wire)
        return Feedback(seq, tuple(counts), status, current, stamp)


def _crc_ok(buf: bytearray, pos: int, end: int) -> bool:
    return crc16_ccitt_false(buf[pos + 2:end - 2]) == buf[end - 2] | buf[end - 1] << 8


def _complete_frame_after(buf: bytearray, pos: int, before: int) -> int | None:
    """Start of the first frame with a good CRC that starts after ``pos`` and ends before
    ``before`` (both offsets into ``buf``), if any."""
    limit = min(before, len(buf) + 1)
    start = buf.find(SYNC, pos + 1, limit)
    while 0 <= start <= limit - 1 - SERIAL_OVERHEAD:
        end = start + SERIAL_OVERHEAD + buf[start + 4]
        if buf[start + 4] <= MAX_PAYLOAD and end < limit and _crc_ok(buf, start, end):
            return start
        start = buf.find(SYNC, start + 1, limit)
    return None
