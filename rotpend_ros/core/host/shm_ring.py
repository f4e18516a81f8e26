"""Shared memory between the rig process and its ROS face: a sample/event ring and sequenced
slots, none of which ever makes the rig side wait for its peer.

One ``multiprocessing.shared_memory`` segment holds, in this order (numpy structured dtypes,
native little-endian, 8-byte aligned; doc/hardware.md "The rig process's shared memory"):

* a header (:data:`HEADER`): magic, layout version, ring capacity, and ``written``, the number
  of records the rig has published;
* the slots (:class:`Slot`, one seqlock each): ``command`` (driver_node's latest set-point in
  volts with its own count), ``request`` / ``reply`` (enable, clear_fault, calibrate and their
  answers), ``heartbeat`` (driver_node's count and clock), ``status`` (the rig's counters as
  JSON text), ``law`` (a pickled controller for the in-loop law's new gains);
* the ring (:data:`RECORD` x capacity): samples and events, record ``k`` in slot
  ``k % capacity``.

Rules. Every slot and ring record has one writer. A write makes its ``seq`` odd, writes the
payload, then makes ``seq`` even (ring record ``k``: ``2k + 1`` then ``2k + 2``); the ring's
``written`` grows after the record is complete. A reader copies, then reads ``seq`` again: a
copy whose ``seq`` was odd, or changed, or (ring) is not ``2k + 2`` is torn or overwritten and
is never returned; a ring reader more than ``capacity`` records behind skips to the oldest
record still there and counts the ones it lost (:attr:`RingReader.lost`). Neither side takes a
lock, so a reader that stops for seconds costs the writer nothing. The ordering of the stores
and loads is the CPU's: x86-64 keeps stores in order and loads in order, which is what the
seqlock needs (tested with a writer in another process, test/test_shm_ring.py); a weakly
ordered CPU (ARM) would need barriers Python cannot issue, and is not tested.

Hand-written rather than a library: the candidates on PyPI (posix_ipc, a message queue) block
or copy through the kernel, and the ring must cost the rig one memory write per sample.
"""
from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory
from typing import Any

import numpy as np

MAGIC = b'RPRIG01'
VERSION = 2
MAX_JOINTS = 3
TEXT_BYTES = 192
STATUS_BYTES = 16384

#: ring record kinds
SAMPLE, EVENT = 1, 2
#: event codes (RECORD ``code`` of an EVENT)
EV_READY, EV_START_FAILED, EV_FAULT, EV_WARNING, EV_STOPPED = 1, 2, 3, 4, 5
EVENT_NAMES = {EV_READY: 'ready', EV_START_FAILED: 'start_failed', EV_FAULT: 'fault',
               EV_WARNING: 'warning', EV_STOPPED: 'stopped'}
#: the driver's state in a SAMPLE's ``code`` (DriverCore.state when the sample was taken)
STATES = ('disarmed', 'armed', 'fault')
#: request ops (REQUEST ``op``); the LAW ones for driver.control in_loop: the controller's
#: enable / disable, and new gains (the controller pickled in the ``law`` slot)
OP_ENABLE, OP_DISABLE, OP_CLEAR_FAULT, OP_CALIBRATE = 1, 2, 3, 4
OP_LAW_ENABLE, OP_LAW_DISABLE, OP_LAW_RETUNE = 5, 6, 7
#: bytes of the ``law`` slot (a pickled controller: about 60 kB for furuta.yaml's)
LAW_BYTES = 1 << 20

HEADER = np.dtype([('magic', 'S8'), ('version', '<u4'), ('capacity', '<u4'),
                   ('written', '<u8')], align=True)
#: one ring record: a sample (host_t, device_t, n joints; with the in-loop law, the
#: set-point it sent for the sample, V, and its mode, MODES index + 1) or an event (code, text)
RECORD = np.dtype([('seq', '<u8'), ('kind', '<u4'), ('code', '<u4'), ('host_t', '<f8'),
                   ('device_t', '<f8'), ('command', '<f8'), ('n', '<u4'), ('mode', '<u4'),
                   ('position', '<f8', (MAX_JOINTS,)), ('velocity', '<f8', (MAX_JOINTS,)),
                   ('effort', '<f8', (MAX_JOINTS,)), ('text', f'S{TEXT_BYTES}')], align=True)
#: driver_node's latest command: ``count`` grows by one per command
COMMAND = np.dtype([('seq', '<u8'), ('count', '<u8'), ('volts', '<f8'), ('host_t', '<f8')],
                   align=True)
REQUEST = np.dtype([('seq', '<u8'), ('id', '<u8'), ('op', '<u4'), ('pad', '<u4')], align=True)
REPLY = np.dtype([('seq', '<u8'), ('id', '<u8'), ('ok', '<u4'), ('pad', '<u4'),
                  ('text', f'S{TEXT_BYTES}')], align=True)
#: driver_node's heartbeat: ``count`` and its monotonic clock, s
HEARTBEAT = np.dtype([('seq', '<u8'), ('count', '<u8'), ('host_t', '<f8')], align=True)
STATUS = np.dtype([('seq', '<u8'), ('length', '<u4'), ('pad', '<u4'),
                   ('text', f'S{STATUS_BYTES}')], align=True)
#: driver_node's latest controller for the in-loop law (pickled), read on OP_LAW_RETUNE
LAW = np.dtype([('seq', '<u8'), ('length', '<u4'), ('pad', '<u4'), ('data', f'S{LAW_BYTES}')],
               align=True)
#: segments this process created (attach must not untrack them)
_CREATED_HERE: set[str] = set()
SLOTS = (('command', COMMAND), ('request', REQUEST), ('reply', REPLY),
         ('heartbeat', HEARTBEAT), ('status', STATUS), ('law', LAW))


def struct_format(dtype: np.dtype) -> str:
    """The struct format of a record dtype (little-endian, no implicit padding)."""
    codes = {'u8': 'Q', 'u4': 'I', 'f8': 'd'}
    out = '<'
    for name in dtype.names:
        field = dtype.fields[name][0]
        base, shape = (field.subdtype if field.subdtype else (field, ()))
        count = int(np.prod(shape)) if shape else 1
        out += f'{base.itemsize}s' if base.kind == 'S' else \
            f'{count if count > 1 else ""}{codes[base.str[1:]]}'
    if struct.calcsize(out) != dtype.itemsize:
        raise ValueError(f'{dtype} is padded: no struct format')
    return out


_SEQ = struct.Struct('<Q')


class Slot:
    """One seqlocked record of ``dtype`` (first field ``seq``, scalar or text fields) at
    ``offset`` of ``buf``, with a single writer; struct reads and writes it in place (a numpy
    copy of a record costs about ten times as much).

    Parameters
    ----------
    buf : memoryview
        The shared buffer.
    offset : int
        Where the record starts, bytes.
    dtype : numpy.dtype
        Its layout.
    """

    def __init__(self, buf: memoryview, offset: int, dtype: np.dtype) -> None:
        self.buf, self.offset = buf, offset
        self.names = dtype.names
        self.body = struct.Struct('<' + struct_format(dtype)[2:])  # after the seq
        self.defaults = tuple(b'' if dtype.fields[n][0].kind == 'S' else 0
                              for n in self.names[1:])

    @property
    def seq(self) -> int:
        """The sequence word: odd while a write is in progress."""
        return _SEQ.unpack_from(self.buf, self.offset)[0]

    def write(self, **fields: Any) -> None:
        """Replace the record with ``fields`` (missing ones: zero); the writer only, never
        waits."""
        seq = self.seq
        seq += 1 if seq % 2 == 0 else 2
        _SEQ.pack_into(self.buf, self.offset, seq)  # odd: being written
        self.body.pack_into(self.buf, self.offset + _SEQ.size, *(
            fields.get(name, default) for name, default in zip(self.names[1:], self.defaults)))
        _SEQ.pack_into(self.buf, self.offset, seq + 1)  # even: complete

    def read(self, attempts: int = 8) -> dict[str, Any] | None:
        """A consistent copy (field -> value), or None when every attempt met a write in
        progress (the caller tries again later; never waits)."""
        for _ in range(attempts):
            before = self.seq
            if before % 2:
                continue
            body = self.body.unpack_from(self.buf, self.offset + _SEQ.size)
            if self.seq == before:
                return dict(zip(self.names, (before, *body)))
        return None

    @property
    def version(self) -> int:
        """Completed writes so far."""
        return self.seq // 2


def layout_size(capacity: int) -> int:
    """Bytes of a segment with a ring of ``capacity`` records."""
    return HEADER.itemsize + sum(dtype.itemsize for _, dtype in SLOTS) + \
        capacity * RECORD.itemsize


@dataclass
class RigShm:
    """The segment mapped as numpy views (:func:`create` or :func:`attach`).

    Attributes
    ----------
    shm : SharedMemory
        The mapping (``shm.name`` is what the other side attaches to).
    header : numpy.ndarray
        One :data:`HEADER` record.
    slots : dict
        Name -> :class:`Slot` (command, request, reply, heartbeat, status, law).
    records : numpy.ndarray
        The ring, :data:`RECORD` x capacity.
    owner : bool
        True for the side that created it (and unlinks it).
    """

    shm: shared_memory.SharedMemory
    header: np.ndarray
    slots: dict[str, Slot]
    records: np.ndarray
    owner: bool

    @property
    def name(self) -> str:
        return self.shm.name

    @property
    def capacity(self) -> int:
        return int(self.header['capacity'][0])

    def close(self) -> None:
        """Drop the views and unmap; the owner also unlinks the segment."""
        self.slots, self.header, self.records = {}, np.zeros(1, HEADER), np.zeros(0, RECORD)
        self.shm.close()
        if self.owner:
            self.shm.unlink()
            _CREATED_HERE.discard(self.shm.name)


def _map(shm: shared_memory.SharedMemory, capacity: int, owner: bool) -> RigShm:
    buf, offset = shm.buf, 0
    header = np.ndarray((1,), HEADER, buf, offset)
    offset += HEADER.itemsize
    slots = {}
    for name, dtype in SLOTS:
        slots[name] = Slot(buf, offset, dtype)
        offset += dtype.itemsize
    records = np.ndarray((capacity,), RECORD, buf, offset)
    return RigShm(shm, header, slots, records, owner)


def create(capacity: int = 4096) -> RigShm:
    """A zeroed segment with a ring of ``capacity`` records (the parent's side)."""
    if capacity < 2:
        raise ValueError(f'ring capacity {capacity}: at least 2 records')
    shm = shared_memory.SharedMemory(create=True, size=layout_size(capacity))
    _CREATED_HERE.add(shm.name)
    shm.buf[:] = b'\0' * len(shm.buf)
    mapped = _map(shm, capacity, owner=True)
    mapped.header['magic'], mapped.header['version'] = MAGIC, VERSION
    mapped.header['capacity'] = capacity
    return mapped


def attach(name: str) -> RigShm:
    """Map the segment ``name`` another process created (ValueError if it is no rig
    segment of this layout)."""
    shm = shared_memory.SharedMemory(name=name)
    header = np.ndarray((1,), HEADER, shm.buf, 0)
    if bytes(header['magic'][0]) != MAGIC or int(header['version'][0]) != VERSION:
        found = (bytes(header['magic'][0]), int(header['version'][0]))
        del header
        shm.close()
        raise ValueError(f'shared memory {name!r} holds {found}, not a rig segment version '
                         f'{VERSION}')
    capacity = int(header['capacity'][0])
    del header
    if shm.name not in _CREATED_HERE:
        # Python 3.11's resource tracker would unlink a segment it merely saw attached when
        # this process exits; the creator owns it.
        resource_tracker.unregister(shm._name, 'shared_memory')  # type: ignore[attr-defined]
    return _map(shm, capacity, owner=False)


#: RECORD, and RECORD after its ``seq``, as struct packs them (one pack_into is a few
#: microseconds where a numpy record assignment takes about thirty)
_RECORD = struct.Struct(struct_format(RECORD))
_BODY = struct.Struct('<' + struct_format(RECORD)[2:])


class RingWriter:
    """The rig's side of the ring: one record per call, never waits for a reader."""

    def __init__(self, mem: RigShm) -> None:
        self.buf = mem.shm.buf
        self.base = mem.records.ctypes.data - mem.header.ctypes.data  # the ring's offset
        self.capacity = mem.capacity
        self.written_view = mem.header['written']
        self.written_at = HEADER.fields['written'][1]
        self.written = int(self.written_view[0])

    def push(self, kind: int, code: int = 0, host_t: float = 0.0, device_t: float = 0.0,
             position: Any = (), velocity: Any = (), effort: Any = (), text: str = '',
             command: float = 0.0, mode: int = 0) -> int:
        """Publish one record; returns its number ``k``."""
        k = self.written
        at = self.base + (k % self.capacity) * RECORD.itemsize
        n = len(position)
        pad = (0.0,) * (MAX_JOINTS - n)
        # odd first: a reader of the record this one replaces sees the change
        _SEQ.pack_into(self.buf, at, 2 * k + 1)
        _BODY.pack_into(self.buf, at + _SEQ.size, kind, code, host_t, device_t, command, n,
                        mode, *position, *pad, *velocity, *pad, *effort, *pad,
                        text.encode('utf-8', 'replace')[:TEXT_BYTES])
        _SEQ.pack_into(self.buf, at, 2 * k + 2)
        self.written = k + 1
        _SEQ.pack_into(self.buf, self.written_at, k + 1)
        return k

    def sample(self, host_t: float, device_t: float, position: Any, velocity: Any,
               effort: Any, state: int = 0, command: float = 0.0, mode: int = 0) -> int:
        """Publish one sample (angles rad, rates rad/s, efforts N m, times s; ``state`` the
        index of the driver's state in STATES; ``command`` V and ``mode`` the in-loop law's,
        mode 0 when there is none)."""
        return self.push(SAMPLE, state, host_t, device_t, position, velocity, effort,
                         command=command, mode=mode)

    def event(self, code: int, text: str, host_t: float = 0.0) -> int:
        """Publish one event (an ``EV_*`` code and its text, cut to TEXT_BYTES)."""
        return self.push(EVENT, code, host_t, text=text)


class RingReader:
    """One reader of the ring; any number may read at once, each with its own position.

    Parameters
    ----------
    mem : RigShm
        The mapped segment.
    from_start : bool
        Start at the oldest record still in the ring (default); False: at the next one
        written.
    """

    def __init__(self, mem: RigShm, from_start: bool = True) -> None:
        self.buf = mem.shm.buf
        self.base = mem.records.ctypes.data - mem.header.ctypes.data  # the ring's offset
        self.capacity = mem.capacity
        self.written_at = HEADER.fields['written'][1]
        head = _SEQ.unpack_from(self.buf, self.written_at)[0]
        self.next = max(0, head - self.capacity) if from_start else head
        #: records overwritten before this reader copied them (a reader too far behind)
        self.lost = 0
        #: records returned so far
        self.taken = 0
        #: of the lost: records overwritten while this reader copied them (counted in lost)
        self.torn = 0

    def read(self, limit: int | None = None) -> list[dict[str, Any]]:
        """The records written since the last call, oldest first, as copies (field ->
        value; position, velocity and effort as tuples of MAX_JOINTS)."""
        head = _SEQ.unpack_from(self.buf, self.written_at)[0]
        if head - self.next > self.capacity:
            self.lost += head - self.capacity - self.next
            self.next = head - self.capacity
        end = head if limit is None else min(head, self.next + limit)
        out = []
        m = MAX_JOINTS
        for k in range(self.next, end):
            at = self.base + (k % self.capacity) * RECORD.itemsize
            v = _RECORD.unpack_from(self.buf, at)
            if v[0] != 2 * k + 2 or _SEQ.unpack_from(self.buf, at)[0] != 2 * k + 2:
                self.torn += 1  # overwritten before or while it was copied
                self.lost += 1
                continue
            out.append({'seq': v[0], 'kind': v[1], 'code': v[2], 'host_t': v[3],
                        'device_t': v[4], 'command': v[5], 'n': v[6], 'mode': v[7],
                        'position': v[8:8 + m], 'velocity': v[8 + m:8 + 2 * m],
                        'effort': v[8 + 2 * m:8 + 3 * m], 'text': v[8 + 3 * m]})
        self.taken += len(out)
        self.next = max(self.next, end)
        return out


def notify(fd: int) -> None:
    """Wake the reader of ``fd`` (a non-blocking eventfd): never waits."""
    try:
        os.eventfd_write(fd, 1)
    except OSError:
        pass  # the counter is full (BlockingIOError) or the peer closed it: the ring has it


def record_text(record: dict[str, Any]) -> str:
    """The text of a ring record or reply, decoded."""
    return bytes(record['text']).rstrip(b'\0').decode('utf-8', 'replace')


def write_status(slot: Slot, report: dict[str, Any]) -> None:
    """The rig's counters as JSON into the status slot (cut at STATUS_BYTES)."""
    data = json.dumps(report, default=str).encode()[:STATUS_BYTES]
    slot.write(length=len(data), text=data)


def write_law(slot: Slot, data: bytes) -> None:
    """A pickled controller into the law slot (ValueError beyond LAW_BYTES)."""
    if len(data) > LAW_BYTES:
        raise ValueError(f'controller of {len(data)} bytes: the law slot holds {LAW_BYTES}')
    slot.write(length=len(data), data=data)


def read_law(slot: Slot) -> bytes | None:
    """The law slot's bytes, or None (empty, or a write in progress)."""
    copy = slot.read()
    if copy is None or int(copy['length']) == 0:
        return None
    return bytes(copy['data'])[:int(copy['length'])]


def read_status(slot: Slot) -> dict[str, Any] | None:
    """The last complete status, or None (none yet, or a write in progress)."""
    copy = slot.read()
    if copy is None or int(copy['length']) == 0:
        return None
    try:
        return json.loads(bytes(copy['text'])[:int(copy['length'])])
    except ValueError:
        return None
