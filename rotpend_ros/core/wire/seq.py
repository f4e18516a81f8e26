"""Sequence-number tracking: drops, duplicates and reordering in wrapping arithmetic."""
from __future__ import annotations

import enum

from rotpend_ros.core.wire.messages import check_int
from rotpend_ros.core.wrapping import wrap_delta as seq_delta

__all__ = ['SeqTracker', 'SeqVerdict', 'seq_delta']


class SeqVerdict(enum.Enum):
    """How a received sequence number relates to the ones before it."""

    FIRST = 'first'
    NEXT = 'next'
    GAP = 'gap'
    DUPLICATE = 'duplicate'
    LATE = 'late'
    RESYNC = 'resync'

    @property
    def fresh(self) -> bool:
        """True if the message is newer than all before it and should be used."""
        return self in (SeqVerdict.FIRST, SeqVerdict.NEXT, SeqVerdict.GAP, SeqVerdict.RESYNC)


class SeqTracker:
    """Classifies successive sequence numbers and counts drops, duplicates and reordering.

    Parameters
    ----------
    bits : int
        Sequence number width: 16 on serial, 8 on CAN (``Transport.seq_bits``).
    reorder_window : int
        A number at most this far behind the newest is late (out of order); one further behind
        means the sender restarted, and tracking resynchronises on it.
    """

    def __init__(self, bits: int, reorder_window: int = 8) -> None:
        check_int('bits', bits, 2, 32)
        check_int('reorder_window', reorder_window, 0, (1 << (bits - 1)) - 1)
        self.bits = bits
        self.reorder_window = reorder_window
        self.last: int | None = None
        self.received = 0
        self.dropped = 0
        self.duplicates = 0
        self.out_of_order = 0
        self.resyncs = 0

    def update(self, seq: int) -> SeqVerdict:
        """Take the next received sequence number and classify it.

        Raises
        ------
        ValueError
            If ``seq`` is not in [0, 2**bits).
        """
        check_int('seq', seq, 0, (1 << self.bits) - 1)
        self.received += 1
        if self.last is None:
            self.last = seq
            return SeqVerdict.FIRST
        delta = seq_delta(seq, self.last, self.bits)
        if delta == 0:
            self.duplicates += 1
            return SeqVerdict.DUPLICATE
        if -self.reorder_window <= delta < 0:
            self.out_of_order += 1
            return SeqVerdict.LATE
        self.last = seq
        if delta < 0:
            self.resyncs += 1
            return SeqVerdict.RESYNC
        self.dropped += delta - 1
        return SeqVerdict.NEXT if delta == 1 else SeqVerdict.GAP

    def as_dict(self) -> dict[str, int]:
        """Counters by name, for diagnostics."""
        return {'received': self.received, 'dropped': self.dropped,
                'duplicates': self.duplicates, 'out_of_order': self.out_of_order,
                'resyncs': self.resyncs}
