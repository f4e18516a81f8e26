"""Wire protocol v1: round trips, golden frames, refusal counters, fuzzing, resynchronisation."""
import dataclasses
import itertools
import random

from hypothesis import given, settings, strategies as st
import pytest

from rotpend_ros.core.wire import (
    CanFrame, CanFrameDecoder, CanIds, Command, crc16_ccitt_false, DecodeStats, encode_can,
    encode_serial, Feedback, Heartbeat, MAX_PAYLOAD, SeqTracker, SeqVerdict, SerialFrameDecoder,
    SetpointMode, Status, SYNC, WireConfig)

IDS = CanIds(feedback=0x101, feedback_ext=0x102, command=0x201, heartbeat=0x202)
CONFIGS = [WireConfig(n, bits) for n in (2, 3) for bits in (8, 12, 16, 24, 32)]
FUZZ_FRAMES = 100_000


def crc_reference(data: bytes) -> int:
    """Bit-by-bit CRC-16/CCITT-FALSE, the textbook definition."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
    return crc


def feedbacks(wire: WireConfig) -> st.SearchStrategy:
    return st.builds(
        Feedback, seq=st.integers(0, 0xFFFF),
        counts=st.tuples(*[st.integers(0, 2**wire.counter_bits - 1)] * wire.n_channels),
        status=st.integers(0, 15).map(Status), current_ma=st.none() | st.integers(-32768, 32767),
        timestamp_us=st.integers(0, 2**32 - 1))


commands = st.one_of(
    st.builds(Command, seq=st.integers(0, 0xFFFF), enable=st.booleans(),
              setpoint=st.integers(-32768, 32767), mode=st.just(SetpointMode.CURRENT_MA)),
    st.builds(Command, seq=st.integers(0, 0xFFFF), enable=st.booleans(),
              setpoint=st.integers(-32767, 32767), mode=st.just(SetpointMode.DUTY_Q15)))
heartbeats = st.builds(Heartbeat, seq=st.integers(0, 0xFFFF))


def messages(wire: WireConfig) -> st.SearchStrategy:
    return st.one_of(feedbacks(wire), commands, heartbeats)


def random_message(rng: random.Random, wire: WireConfig):
    kind = rng.randrange(3)
    seq = rng.randrange(0x10000)
    if kind == 0:
        return Feedback(seq, tuple(rng.getrandbits(wire.counter_bits)
                                   for _ in range(wire.n_channels)),
                        Status(rng.randrange(16)),
                        rng.choice((None, rng.randrange(-32768, 32768))), rng.getrandbits(32))
    if kind == 1:
        return Command(seq, rng.random() < 0.5, rng.randrange(-32767, 32768),
                       rng.choice(list(SetpointMode)))
    return Heartbeat(seq)


def can_seq(msg):
    return dataclasses.replace(msg, seq=msg.seq & 0xFF)


# --- CRC and golden frames (test vectors for firmware authors) -----------------------------------

@pytest.mark.unit
def test_crc_is_ccitt_false():
    assert crc16_ccitt_false(b'123456789') == 0x29B1
    rng = random.Random(1)
    for _ in range(200):
        data = rng.randbytes(rng.randrange(64))
        assert crc16_ccitt_false(data) == crc_reference(data)


GOLDEN_FEEDBACK = Feedback(seq=0x1234, counts=(0x0102, 0xFFFF), current_ma=-2,
                           status=Status.ENABLED | Status.OVER_CURRENT, timestamp_us=0x0A0B0C0D)


@pytest.mark.unit
def test_golden_serial_frames():
    assert encode_serial(GOLDEN_FEEDBACK).hex(' ') == (
        'a5 5a 01 01 0b 34 12 15 fe ff 0d 0c 0b 0a 02 01 ff ff ca 11')
    assert encode_serial(Command(0x0102, True, -1000)).hex(' ') == (
        'a5 5a 01 02 03 02 01 01 18 fc a0 79')
    assert encode_serial(Command(5, False, 32767, SetpointMode.DUTY_Q15)).hex(' ') == (
        'a5 5a 01 02 03 05 00 02 ff 7f 5e 19')
    assert encode_serial(Heartbeat(0xBEEF)).hex(' ') == 'a5 5a 01 03 00 ef be 18 66'


@pytest.mark.unit
def test_golden_can_frames():
    frames = encode_can(GOLDEN_FEEDBACK, IDS)
    assert [(f.can_id, f.data.hex(' ')) for f in frames] == [
        (0x101, '34 15 fe ff 0d 0c 0b 0a'), (0x102, '34 00 02 01 ff ff')]
    assert [(f.can_id, f.data.hex(' ')) for f in encode_can(Command(0x0102, True, -1000))] == [
        (0x201, '02 01 18 fc')]
    assert [(f.can_id, f.data.hex(' ')) for f in encode_can(Heartbeat(0xBEEF))] == [
        (0x202, 'ef')]
    wide = encode_can(Feedback(7, (1, 2, 3)), IDS, WireConfig(3, 32))
    assert [(f.can_id, f.data.hex(' ')) for f in wide[1:]] == [
        (0x102, '07 00 01 00 00 00'), (0x102, '07 01 02 00 00 00'), (0x102, '07 02 03 00 00 00')]


@pytest.mark.unit
@pytest.mark.parametrize('n,bits,frames', [(2, 8, 2), (3, 16, 2), (2, 24, 2), (3, 24, 3),
                                           (2, 32, 3), (3, 32, 4)])
def test_can_frames_per_sample_as_documented(n, bits, frames):
    wire = WireConfig(n, bits)
    encoded = encode_can(Feedback(0, (0,) * n), IDS, wire)
    assert len(encoded) == wire.can_frames_per_feedback == frames
    assert all(len(f.data) <= 8 for f in encoded)


# --- round trips ---------------------------------------------------------------------------------

@pytest.mark.unit
@pytest.mark.parametrize('wire', CONFIGS, ids=str)
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_serial_round_trip(wire, data):
    msgs = data.draw(st.lists(messages(wire), min_size=1, max_size=8))
    stream = b''.join(encode_serial(m, wire) for m in msgs)
    decoder = SerialFrameDecoder(wire)
    cut = data.draw(st.integers(0, len(stream)))  # any split of the stream between two reads
    assert decoder.feed(stream[:cut]) + decoder.feed(stream[cut:]) == msgs
    assert decoder.stats.errors == 0 and decoder.stats.bytes_discarded == 0
    assert decoder.pending == 0


@pytest.mark.unit
@pytest.mark.parametrize('wire', CONFIGS, ids=str)
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_can_round_trip_any_frame_order(wire, data):
    msg = data.draw(messages(wire))
    frames = data.draw(st.permutations(encode_can(msg, IDS, wire)))
    decoder = CanFrameDecoder(IDS, wire)
    out = [m for m in map(decoder.decode, frames) if m is not None]
    assert out == [can_seq(msg)]
    assert decoder.stats.frames_ok == len(frames) and decoder.stats.errors == 0


@pytest.mark.unit
def test_can_consecutive_samples_and_incomplete_sample_counted():
    wire = WireConfig(3, 24)
    decoder = CanFrameDecoder(IDS, wire)
    first, second = (Feedback(s, (s, 2, 3), current_ma=s) for s in (10, 11))
    frames = encode_can(first, IDS, wire)
    out = [decoder.decode(f) for f in frames[:-1]]  # last frame of sample 10 lost
    out += [decoder.decode(f) for f in encode_can(second, IDS, wire)]
    assert [m for m in out if m is not None] == [second]
    assert decoder.stats.incomplete_samples == 1


@pytest.mark.unit
def test_encoders_refuse_messages_that_do_not_fit_the_wire():
    with pytest.raises(ValueError):
        encode_serial(Feedback(0, (0, 0, 0)), WireConfig(2, 16))
    with pytest.raises(ValueError):
        encode_can(Feedback(0, (0, 256)), IDS, WireConfig(2, 8))
    with pytest.raises(TypeError):
        encode_serial('hello')


@pytest.mark.unit
@pytest.mark.parametrize('make', [
    lambda: Feedback(0x10000, (0, 0)), lambda: Feedback(0, (0,)), lambda: Feedback(0, (-1, 0)),
    lambda: Feedback(0, (0, 0), current_ma=40000), lambda: Feedback(0, (0, 0), status=16),
    lambda: Command(0, True, -32768, SetpointMode.DUTY_Q15), lambda: Command(0, True, 1.5),
    lambda: Heartbeat(-1), lambda: WireConfig(4, 16), lambda: WireConfig(2, 33),
    lambda: CanIds(feedback=0x800), lambda: CanIds(command=0x101)])
def test_constructors_validate(make):
    with pytest.raises(ValueError):
        make()


# --- each refusal is counted where it belongs ----------------------------------------------------

def frame_with(kind: int, payload: bytes, version: int = 1, seq: int = 1) -> bytes:
    body = bytes([version, kind, len(payload)]) + seq.to_bytes(2, 'little') + payload
    return SYNC + body + crc16_ccitt_false(body).to_bytes(2, 'little')


@pytest.mark.unit
@pytest.mark.parametrize('data,counter', [
    (frame_with(0x02, b'\x01\x00\x00', version=2), 'version_errors'),
    (frame_with(0x7F, b'abc'), 'unknown_type'),
    (frame_with(0x03, b'\x00'), 'length_errors'),
    (frame_with(0x02, b'\x04\x00\x00'), 'payload_errors'),  # reserved command flag
    (frame_with(0x02, b'\x02\x00\x80'), 'payload_errors'),  # duty -32768
    (frame_with(0x01, b'\x20' + bytes(10)), 'payload_errors'),  # reserved status bit
    (frame_with(0x01, b'\x00\x05\x00' + bytes(8)), 'payload_errors'),  # current, flag clear
    (frame_with(0x01, bytes(7) + b'\x00\x00\x00\x10'), 'payload_errors'),  # count >= 2**12
])
def test_serial_frames_with_good_crc_refused_and_counted(data, counter):
    decoder = SerialFrameDecoder(WireConfig(2, 12))
    assert decoder.feed(data + encode_serial(Heartbeat(9))) == [Heartbeat(9)]
    assert getattr(decoder.stats, counter) == 1 and decoder.stats.errors == 1
    assert decoder.stats.bytes_discarded == 0  # skipped whole, no resync needed


@pytest.mark.unit
def test_serial_bad_crc_bad_length_and_truncation_counted():
    good = encode_serial(Heartbeat(3))
    decoder = SerialFrameDecoder()
    bad_crc = good[:-1] + bytes([good[-1] ^ 1])
    bad_len = SYNC + bytes([1, 3, MAX_PAYLOAD + 1, 0, 0])
    assert decoder.feed(bad_crc + bad_len + good + good[:5]) == [Heartbeat(3)]
    stats = decoder.stats
    assert (stats.crc_errors, stats.length_errors) == (1, 1)
    decoder.flush()
    assert stats.truncated == 1 and decoder.pending == 0
    assert stats.bytes_in == stats.bytes_accepted + stats.bytes_discarded


@pytest.mark.unit
@pytest.mark.parametrize('frame,counter', [
    (CanFrame(0x101, bytes(7)), 'dlc_errors'),
    (CanFrame(0x102, bytes(1)), 'dlc_errors'),
    (CanFrame(0x102, bytes(5)), 'dlc_errors'),
    (CanFrame(0x201, bytes(3)), 'dlc_errors'),
    (CanFrame(0x202, b''), 'dlc_errors'),
    (CanFrame(0x300, bytes(8)), 'unknown_id'),
    (CanFrame(0x1201, bytes(4)), 'unknown_id'),  # beyond 11 bits
    (CanFrame(0x201, bytes(4), extended=True), 'extended_id'),
    (CanFrame(0x201, b'', remote=True), 'frame_type_errors'),
    (CanFrame(0x201, bytes(4), fd=True), 'frame_type_errors'),
    (CanFrame(0x201, bytes(4), error=True), 'frame_type_errors'),
    (CanFrame(0x101, b'\x00\x40' + bytes(6)), 'payload_errors'),
    (CanFrame(0x102, b'\x00\x01' + bytes(4)), 'payload_errors'),  # first not a multiple of P
    (CanFrame(0x102, b'\x00\x03' + bytes(4)), 'payload_errors'),  # first beyond the channels
    (CanFrame(0x201, b'\x00\x80\x00\x00'), 'payload_errors'),
])
def test_can_frames_refused_and_counted(frame, counter):
    decoder = CanFrameDecoder(IDS, WireConfig(3, 16))
    assert decoder.decode(frame) is None
    assert getattr(decoder.stats, counter) == 1 and decoder.stats.errors == 1
    assert decoder.stats.frames_ok == 0


@pytest.mark.unit
def test_can_duplicate_frames_counted():
    decoder = CanFrameDecoder(IDS)
    frames = encode_can(Feedback(4, (1, 2)), IDS)
    assert decoder.decode(frames[0]) is None
    assert decoder.decode(frames[0]) is None  # duplicate within the pending sample
    assert decoder.decode(frames[1]) == Feedback(4, (1, 2))
    assert decoder.decode(frames[1]) is None  # late duplicate of a completed sample
    assert decoder.stats.duplicate_frames == 2 and decoder.stats.incomplete_samples == 0


# --- fuzzing -------------------------------------------------------------------------------------

def mutate(rng: random.Random, frame: bytes) -> bytes:
    """One of the corruptions a serial line or a buggy sender produces."""
    data = bytearray(frame)
    kind = rng.randrange(6)
    i = rng.randrange(len(data))
    if kind == 0:
        data[i] ^= 1 << rng.randrange(8)
    elif kind == 1:
        data[i] = rng.randrange(256)
    elif kind == 2:
        data.insert(i, rng.randrange(256))
    elif kind == 3:
        del data[i]
    elif kind == 4:
        del data[max(i, 1):]  # at least one byte arrives
    else:
        for _ in range(rng.randrange(2, 6)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    return bytes(data)


@pytest.mark.unit
@pytest.mark.timeout(60)
def test_fuzz_serial_random_bytes_never_raise_and_every_byte_is_accounted():
    rng = random.Random(2024)
    decoder = SerialFrameDecoder(WireConfig(3, 24))
    out = []
    for _ in range(FUZZ_FRAMES):
        chunk = rng.randbytes(rng.randrange(1, 40))
        if rng.random() < 0.2:  # plenty of sync patterns, so headers and CRCs get checked
            chunk = SYNC + bytes([1, rng.randrange(1, 4), rng.randrange(64)]) + chunk
        out += decoder.feed(chunk)
    s = decoder.stats
    assert s.bytes_in == s.bytes_accepted + s.bytes_discarded + decoder.pending
    assert s.crc_errors + s.length_errors > 10_000
    assert s.messages == len(out) and s.frames_ok == len(out)
    assert len(out) < 5  # a random frame passes a 16-bit CRC rarely


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_fuzz_serial_mutated_frames_decode_identically_or_are_counted():
    rng = random.Random(7)
    wire = WireConfig(2, 16)
    decoder = SerialFrameDecoder(wire)
    identical = counted = collisions = 0
    for _ in range(FUZZ_FRAMES):
        msg = random_message(rng, wire)
        mutated = mutate(rng, encode_serial(msg, wire))
        before = decoder.stats.errors
        out = decoder.feed(mutated)
        decoder.flush()  # each mutated frame on its own: end of stream after it
        if out == [msg]:
            identical += 1
        elif decoder.stats.errors > before:
            counted += 1
        else:
            # Only a frame that is valid by chance (CRC kept) may decode to something else.
            assert out and all(encode_serial(m, wire) in mutated for m in out), mutated.hex()
            collisions += 1
    s = decoder.stats
    assert identical + counted + collisions == FUZZ_FRAMES
    assert counted > FUZZ_FRAMES * 0.8 and collisions < 10
    assert s.bytes_in == s.bytes_accepted + s.bytes_discarded


@pytest.mark.unit
@pytest.mark.timeout(60)
def test_fuzz_serial_resynchronises_every_valid_frame_between_garbage():
    rng = random.Random(11)
    wire = WireConfig(3, 32)
    sent = [random_message(rng, wire) for _ in range(20_000)]
    parts = []
    for msg in sent:
        parts.append(rng.randbytes(rng.randrange(0, 30)))
        if rng.random() < 0.1:  # garbage that looks like the start of a frame
            parts.append(SYNC + bytes([1, 1, rng.randrange(MAX_PAYLOAD)]))
        parts.append(encode_serial(msg, wire))
    stream = b''.join(parts)
    decoder = SerialFrameDecoder(wire)
    received, pos = [], 0
    while pos < len(stream):  # reads of random size, as from a serial port
        size = rng.randrange(1, 200)
        received += decoder.feed(stream[pos:pos + size])
        pos += size
    assert received == sent  # the last one too: a false header before it does not hold it back
    assert decoder.stats.bytes_discarded > 0 and decoder.stats.crc_errors > 0
    assert decoder.stats.truncated > 0


@pytest.mark.unit
@pytest.mark.timeout(60)
def test_fuzz_can_random_frames_each_accepted_or_counted_once():
    rng = random.Random(99)
    decoder = CanFrameDecoder(IDS, WireConfig(3, 16))
    known = [IDS.feedback, IDS.feedback_ext, IDS.command, IDS.heartbeat]
    for _ in range(FUZZ_FRAMES):
        frame = CanFrame(rng.choice(known) if rng.random() < 0.7 else rng.randrange(1 << 29),
                         rng.randbytes(rng.randrange(0, 9 if rng.random() < 0.95 else 65)),
                         extended=rng.random() < 0.05, remote=rng.random() < 0.02,
                         fd=rng.random() < 0.02, error=rng.random() < 0.01)
        before = decoder.stats.frames_ok + decoder.stats.errors
        decoder.decode(frame)
        assert decoder.stats.frames_ok + decoder.stats.errors == before + 1
    s = decoder.stats
    assert s.frames_in == FUZZ_FRAMES == s.frames_ok + s.errors
    assert min(s.dlc_errors, s.unknown_id, s.extended_id, s.frame_type_errors,
               s.payload_errors, s.duplicate_frames) > 0


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_fuzz_can_mutated_frames_each_accepted_or_counted_once():
    rng = random.Random(5)
    wire = WireConfig(3, 24)
    decoder = CanFrameDecoder(IDS, wire)
    frames_seen = 0
    while frames_seen < FUZZ_FRAMES:
        frames = encode_can(random_message(rng, wire), IDS, wire)
        rng.shuffle(frames)
        for frame in frames:
            if rng.random() < 0.5:
                frame = mutate_can(rng, frame)
            before = decoder.stats.frames_ok + decoder.stats.errors
            msg = decoder.decode(frame)
            assert decoder.stats.frames_ok + decoder.stats.errors == before + 1
            if msg is not None:  # whatever passes is a well-formed message of this wire
                assert len(msg.counts if isinstance(msg, Feedback) else ()) in (0, 3)
            frames_seen += 1
    assert decoder.stats.frames_in == frames_seen
    assert decoder.stats.errors > frames_seen * 0.1


def mutate_can(rng: random.Random, frame: CanFrame) -> CanFrame:
    kind = rng.randrange(5)
    if kind == 0:
        return dataclasses.replace(frame, can_id=frame.can_id ^ (1 << rng.randrange(11)))
    if kind == 1:
        return dataclasses.replace(frame, data=mutate(rng, frame.data + b'\x00')[:8])
    if kind == 2:
        return dataclasses.replace(frame, extended=True)
    if kind == 3:
        return dataclasses.replace(frame, data=frame.data[:rng.randrange(len(frame.data) + 1)])
    data = bytearray(frame.data)
    data[rng.randrange(len(data))] = rng.randrange(256)
    return dataclasses.replace(frame, data=bytes(data))


# --- sequence numbers ----------------------------------------------------------------------------

@pytest.mark.unit
@pytest.mark.parametrize('bits', (8, 16))
def test_seq_tracker_classifies_across_the_wrap(bits):
    top = (1 << bits) - 1
    tracker = SeqTracker(bits, reorder_window=4)
    verdicts = [tracker.update(s) for s in (top - 1, top, 0, 0, 3, 2, 4, 100)]
    assert verdicts == [SeqVerdict.FIRST, SeqVerdict.NEXT, SeqVerdict.NEXT, SeqVerdict.DUPLICATE,
                        SeqVerdict.GAP, SeqVerdict.LATE, SeqVerdict.NEXT, SeqVerdict.GAP]
    assert tracker.as_dict() == {'received': 8, 'dropped': 2 + 95, 'duplicates': 1,
                                 'out_of_order': 1, 'resyncs': 0}
    assert tracker.update(50) is SeqVerdict.RESYNC and tracker.last == 50
    assert [v.fresh for v in (SeqVerdict.GAP, SeqVerdict.LATE, SeqVerdict.DUPLICATE)] == [
        True, False, False]


@pytest.mark.unit
@given(bits=st.sampled_from((8, 16)), start=st.integers(0, 0xFFFF),
       steps=st.lists(st.integers(1, 100), max_size=200))
def test_seq_tracker_counts_every_dropped_number(bits, start, steps):
    tracker = SeqTracker(bits)
    seq = start % (1 << bits)
    tracker.update(seq)
    for step in steps:
        seq = (seq + step) % (1 << bits)
        assert tracker.update(seq).fresh
    assert tracker.dropped == sum(steps) - len(steps)


@pytest.mark.unit
def test_decode_stats_lists_every_error_counter():
    stats = DecodeStats()
    names = set(stats.as_dict())
    assert set(DecodeStats.ERRORS) <= names
    for name in DecodeStats.ERRORS:
        stats.count(name)
    assert stats.errors == len(DecodeStats.ERRORS)
    assert list(itertools.chain(DecodeStats.ERRORS)) == list(dict.fromkeys(DecodeStats.ERRORS))


@pytest.mark.unit
def test_seq_tracker_refuses_numbers_wider_than_its_bits():
    with pytest.raises(ValueError):
        SeqTracker(8).update(256)


def decode_in_reads(stream: bytes, cuts: list[int], wire: WireConfig):
    decoder = SerialFrameDecoder(wire)
    out, last = [], 0
    for cut in sorted(cuts) + [len(stream)]:
        out += decoder.feed(stream[last:cut])
        last = cut
    return out, decoder.stats, decoder.pending


@pytest.mark.unit
@pytest.mark.parametrize('wire', CONFIGS[:4], ids=str)
def test_fuzz_serial_decoding_does_not_depend_on_how_bytes_are_split(wire):
    """One rule for a good frame inside another's span (the enclosing one was cut short), so
    a stream read at once, byte by byte or in random pieces gives the same messages and the
    same counters (a firmware decoding byte by byte agrees with the host)."""
    rng = random.Random(11)
    for _ in range(200):
        parts = []
        for _ in range(rng.randrange(1, 8)):
            frame = encode_serial(random_message(rng, wire), wire)
            roll = rng.random()
            if roll < 0.2:
                frame = frame[:rng.randrange(1, len(frame))]  # cut short
            elif roll < 0.4:
                frame = mutate(rng, frame)
            elif roll < 0.5:
                frame = rng.randbytes(rng.randrange(1, 12))
            parts.append(frame)
        stream = b''.join(parts)
        whole = decode_in_reads(stream, [], wire)
        bytewise = decode_in_reads(stream, list(range(1, len(stream))), wire)
        cuts = rng.sample(range(1, len(stream)), min(5, len(stream) - 1))
        pieces = decode_in_reads(stream, cuts, wire)
        assert whole == bytewise == pieces
