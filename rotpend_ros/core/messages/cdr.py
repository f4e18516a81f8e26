"""The loop's two messages as serialised CDR, both ways, without building ROS message objects.

Per sample the nodes publish a sensor_msgs/JointState (simulator, driver) or a
std_msgs/Float64 (controller) and take the other one in.  rclpy turns each into a Python
message object on the way: the generated class's constructor and a type-checking property
setter per field, then a C conversion; on the way in the same in reverse.  For messages of a
few doubles that is most of the per-sample cost of the callback (README, Performance).  rclpy
publishes ``bytes`` as they are (``Publisher.publish``) and hands ``raw=True`` subscribers the
serialised bytes, so the nodes pack and unpack these two layouts here, with :mod:`struct`.

Hand-written because no library does this for a fixed message: rosbags' CDR codec is a
generic Python serialiser slower than rclpy's own path.  The layout is plain CDR (XCDR1, what
rmw_fastrtps and rmw_cyclonedds put on the wire for ROS 2 types): a 4-byte encapsulation
header (0x0000 big-endian, 0x0001 little-endian, two option bytes), then each field aligned to
its size from the end of that header; strings are a uint32 length counting the terminating NUL;
sequences a uint32 count, their elements aligned to the element's size.  test_cdr checks every
byte against rclpy's ``serialize_message`` and the decoder against ``deserialize_message``.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Sequence

#: little-endian plain CDR: what this module writes
ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_FLOAT64 = struct.Struct('<4sd')
_FLOAT64_IN = {0: struct.Struct('>d'), 1: struct.Struct('<d')}
#: a sequence in a malformed frame may not claim more elements than bytes left
_MAX_SEQUENCE = 1 << 16


class CdrError(ValueError):
    """Bytes that are not a serialised message of the expected type."""


def _pad(offset: int, size: int) -> int:
    """Padding that aligns ``offset`` (from the end of the encapsulation header) to ``size``."""
    return -offset % size


@dataclass(frozen=True)
class JointStateFields:
    """A decoded JointState: header stamp (s, ns), frame id, names, and the three arrays."""

    sec: int
    nanosec: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class JointStateEncoder:
    """sensor_msgs/JointState bytes for fixed joint names, with ``n`` values in each array.

    The names and the frame id fix every offset, so one :class:`struct.Struct` packs a sample:
    the stamp, the constant middle (frame id, names, counts, padding) and the 3 n doubles.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.names = tuple(names)
        n = len(self.names)
        #: the byte positions that are alignment padding (zero here; rclpy leaves them as the
        #: buffer held them, so a byte-for-byte comparison skips them)
        self.padding: list[int] = []
        #: where each array's first double sits in the message (encapsulation included), bytes
        self.array_offsets: list[int] = []
        self._offset = 8  # after the encapsulation header: the stamp (int32 sec, uint32 ns)
        middle = self._string(frame_id) + self._uint32(n)
        for name in self.names:
            middle += self._string(name)
        fmt = ['<4siI', f'{len(middle)}s']
        heads = []
        #: where each array's count sits in the message, bytes
        self.count_offsets: list[int] = []
        for _ in range(3):  # position, velocity, effort
            head = self._align(4)
            self.count_offsets.append(4 + self._offset)
            head += self._uint32(n) + (self._align(8) if n else b'')
            self.array_offsets.append(4 + self._offset)
            self._offset += 8 * n
            fmt += [f'{len(head)}s', f'{n}d']
            heads.append(head)
        self._struct = struct.Struct(''.join(fmt))
        self._middle, self._heads = middle, heads
        self.size = self._struct.size

    def _align(self, size: int) -> bytes:
        pad = _pad(self._offset, size)
        self.padding += range(4 + self._offset, 4 + self._offset + pad)
        self._offset += pad
        return b'\x00' * pad

    def _uint32(self, value: int) -> bytes:
        out = self._align(4) + struct.pack('<I', value)
        self._offset += 4
        return out

    def _string(self, text: str) -> bytes:
        raw = text.encode('utf-8') + b'\x00'
        out = self._uint32(len(raw)) + raw
        self._offset += len(raw)
        return out

    def encode(self, sec: int, nanosec: int, position: Sequence[float],
               velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        """One message: stamp (s, ns), positions (rad), velocities (rad/s), efforts (N m)."""
        h = self._heads
        return self._struct.pack(ENCAPSULATION_LE, sec, nanosec, self._middle,
                                 h[0], *position, h[1], *velocity, h[2], *effort)


class _Reader:
    """Walks CDR bytes with alignment and bounds checks (CdrError past the end)."""

    def __init__(self, data: bytes, big_endian: bool) -> None:
        self.data = data
        self.pos = 4
        e = '>' if big_endian else '<'
        self.u32 = struct.Struct(e + 'I')
        self.i32 = struct.Struct(e + 'i')
        self.endian = e

    def _take(self, size: int, align: int) -> int:
        start = self.pos + _pad(self.pos - 4, align)
        end = start + size
        if end > len(self.data):
            raise CdrError(f'message ends at {len(self.data)} bytes, a field needs {end}')
        self.pos = end
        return start

    def uint32(self) -> int:
        return int(self.u32.unpack_from(self.data, self._take(4, 4))[0])

    def int32(self) -> int:
        return int(self.i32.unpack_from(self.data, self._take(4, 4))[0])

    def count(self, element_size: int) -> int:
        n = self.uint32()
        if n > _MAX_SEQUENCE or n * element_size > len(self.data) - self.pos:
            raise CdrError(f'sequence of {n} elements in a {len(self.data)}-byte message')
        return n

    def string(self) -> str:
        n = self.count(1)
        if n == 0:
            raise CdrError('string without its terminating NUL')
        start = self._take(n, 1)
        raw = self.data[start:start + n]
        if raw[-1] != 0:
            raise CdrError('string without its terminating NUL')
        try:
            return raw[:-1].decode('utf-8')
        except UnicodeDecodeError as err:
            raise CdrError(f'string not UTF-8: {err}') from None

    def doubles(self) -> tuple[float, ...]:
        n = self.count(8)
        if n == 0:
            return ()
        start = self._take(8 * n, 8)
        return struct.unpack_from(f'{self.endian}{n}d', self.data, start)


def _reader(data: bytes) -> _Reader:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f'not plain CDR: encapsulation {bytes(data[:4]).hex() or "missing"}')
    return _Reader(data, big_endian=data[1] == 0)


def decode_joint_state(data: bytes) -> JointStateFields:
    """Any serialised sensor_msgs/JointState (either byte order); CdrError if malformed."""
    r = _reader(data)
    sec, nanosec = r.int32(), r.uint32()
    frame_id = r.string()
    names = tuple(r.string() for _ in range(r.count(5)))
    return JointStateFields(sec, nanosec, frame_id, names, r.doubles(), r.doubles(), r.doubles())


class JointStateDecoder:
    """:func:`decode_joint_state` with a fast path for the layout seen last.

    A publisher sends the same names every sample, so everything between the stamp and the
    position values but the alignment padding repeats byte for byte (rclpy's serialiser
    leaves padding as its buffer held it); while it does, one precompiled unpack reads the
    stamp, the doubles and the other two counts, and the names are those of the cached layout.
    """

    def __init__(self) -> None:
        self._key: list[tuple[int, int, bytes]] = []   # (start, end, bytes) besides padding
        self._layout: tuple[JointStateFields, struct.Struct, int] | None = None

    def _learn(self, data: bytes, fields: JointStateFields) -> None:
        """Cache the layout of this message when its three arrays have one value per name.

        The key is everything between the stamp and the first position (frame id, names,
        the position count and the padding as this publisher leaves it); the velocity and
        effort counts are read by the fast unpack and checked.
        """
        self._layout = None
        n = len(fields.name)
        if data[:4] != ENCAPSULATION_LE or n == 0 or not (
                len(fields.position) == len(fields.velocity) == len(fields.effort) == n):
            return
        own = JointStateEncoder(fields.name, fields.frame_id)
        if own.size != len(data):
            return
        (pos_at, vel_at, eff_at), (_, vel_n, eff_n) = own.array_offsets, own.count_offsets
        fmt = (f'<4xiI{pos_at - 12}x{n}d{vel_n - pos_at - 8 * n}xI{vel_at - vel_n - 4}x{n}d'
               f'{eff_n - vel_at - 8 * n}xI{eff_at - eff_n - 4}x{n}d')
        padding = set(own.padding)
        key, start = [], 12
        for at in range(12, pos_at + 1):
            if at == pos_at or at in padding:
                if at > start:
                    key.append((start, at, bytes(data[start:at])))
                start = at + 1
        self._key = key
        self._layout = (fields, struct.Struct(fmt), own.size)

    def _matches(self, data: bytes, size: int) -> bool:
        return len(data) == size and data[:4] == ENCAPSULATION_LE and all(
            data[a:b] == raw for a, b, raw in self._key)

    def decode(self, data: bytes) -> JointStateFields:
        """The fields of one serialised JointState; CdrError if malformed."""
        layout = self._layout
        if layout is not None and self._matches(data, layout[2]):
            first, unpack, _ = layout
            v = unpack.unpack(data)
            n = len(first.name)
            if v[2 + n] == n and v[3 + 2 * n] == n:  # the velocity and effort counts
                return JointStateFields(v[0], v[1], first.frame_id, first.name, v[2:2 + n],
                                        v[3 + n:3 + 2 * n], v[4 + 2 * n:])
        fields = decode_joint_state(data)
        self._learn(data, fields)
        return fields


def encode_float64(value: float) -> bytes:
    """std_msgs/Float64 bytes."""
    return _FLOAT64.pack(ENCAPSULATION_LE, value)


def decode_float64(data: bytes) -> float:
    """The value of serialised std_msgs/Float64 bytes (either byte order); CdrError if not."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f'not a serialised Float64: {len(data)} bytes, '
                       f'encapsulation {bytes(data[:4]).hex()}')
    return float(_FLOAT64_IN[data[1]].unpack_from(data, 4)[0])


def float64_or_nan(data: bytes) -> float:
    """:func:`decode_float64`, with NaN for bytes that are no Float64: a receiver then refuses
    and counts them as it does a NaN command."""
    try:
        return decode_float64(data)
    except CdrError:
        return math.nan
