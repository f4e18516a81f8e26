"""The rig process's shared memory (core/host/shm_ring.py): a reader never returns a torn or
overwritten record, counts every record it lost, and never holds the writer up; under
interleavings hypothesis draws, writer threads, and a writer in another process."""
import subprocess
import sys
import threading
import time

import pytest
from hypothesis import given, settings, strategies as st

from repo_paths import REPO
from rotpend_ros.core.host import shm_ring as ring


def payload(k):
    """Every field of record ``k`` derived from ``k``: a torn copy mixes two records."""
    return dict(host_t=float(k), device_t=-float(k), position=(k, k + 1.0),
                velocity=(2.0 * k, 3.0), effort=(k % 7, 0.0))


def push(writer, k):
    p = payload(k)
    writer.push(ring.SAMPLE, k % 1000, p['host_t'], p['device_t'], p['position'],
                p['velocity'], p['effort'], text=str(k))


def check_records(records, after=-1):
    """Each record whole (its fields agree with its number), numbers increasing; returns the
    last number."""
    for rec in records:
        k = int(rec['host_t'])
        assert int(rec['seq']) == 2 * k + 2
        assert rec['device_t'] == -k and tuple(rec['position'][:2]) == (k, k + 1.0)
        assert tuple(rec['velocity'][:2]) == (2.0 * k, 3.0) and rec['effort'][0] == k % 7
        assert ring.record_text(rec) == str(k) and int(rec['code']) == k % 1000
        assert int(rec['n']) == 2 and k > after
        after = k
    return after


@pytest.fixture
def mem():
    m = ring.create(16)
    yield m
    m.close()


@pytest.mark.unit
def test_layout_is_aligned_and_the_header_names_it(mem):
    for dtype in (ring.RECORD, ring.COMMAND, ring.REQUEST, ring.REPLY, ring.HEARTBEAT,
                  ring.STATUS, ring.HEADER):
        assert dtype.itemsize % 8 == 0 and dtype.fields.get('seq', (None, 0))[1] == 0
    assert ring.layout_size(16) <= len(mem.shm.buf)
    assert bytes(mem.header['magic'][0]) == ring.MAGIC and mem.capacity == 16
    other = ring.attach(mem.name)
    try:
        assert other.capacity == 16 and not other.owner
    finally:
        other.close()


@pytest.mark.unit
def test_attach_refuses_a_segment_of_another_layout():
    from multiprocessing import shared_memory
    foreign = shared_memory.SharedMemory(create=True, size=4096)
    try:
        with pytest.raises(ValueError, match='not a rig segment'):
            ring.attach(foreign.name)
    finally:
        foreign.close()
        foreign.unlink()


@pytest.mark.unit
def test_slots_and_status_round_trip(mem):
    slot = mem.slots['command']
    assert slot.read()['count'] == 0 and slot.version == 0
    slot.write(count=3, volts=-1.5, host_t=2.0)
    copy = slot.read()
    assert (int(copy['count']), float(copy['volts'])) == (3, -1.5) and slot.version == 1
    assert ring.read_status(mem.slots['status']) is None
    ring.write_status(mem.slots['status'], {'state': 'armed', 'cycles': 12})
    assert ring.read_status(mem.slots['status']) == {'state': 'armed', 'cycles': 12}


@pytest.mark.unit
def test_a_slot_mid_write_is_not_read(mem):
    slot = mem.slots['command']
    slot.write(count=1, volts=1.0)
    seq = slot.seq
    ring._SEQ.pack_into(slot.buf, slot.offset, seq + 1)  # a writer stopped mid-write
    assert slot.read() is None
    ring._SEQ.pack_into(slot.buf, slot.offset, seq + 2)
    assert int(slot.read()['count']) == 1 and slot.version == 2


@pytest.mark.unit
def test_a_reader_far_behind_counts_what_it_lost(mem):
    writer, reader = ring.RingWriter(mem), ring.RingReader(mem)
    for k in range(100):
        push(writer, k)
    got = reader.read()
    check_records(got)
    assert [int(r['host_t']) for r in got] == list(range(84, 100)) and reader.lost == 84
    assert len(reader.read()) == 0
    late = ring.RingReader(mem, from_start=False)
    push(writer, 100)
    assert [int(r['host_t']) for r in late.read()] == [100]


# one step of an interleaving: write n records, read (with a limit), or a write left half
# done (sequence odd) then finished, the moment a reader looks
STEP = st.one_of(st.tuples(st.just('write'), st.integers(1, 40)),
                 st.tuples(st.just('read'), st.one_of(st.none(), st.integers(1, 20))),
                 st.tuples(st.just('torn'), st.integers(0, 15)))


@pytest.mark.unit
@settings(max_examples=200, deadline=None)
@given(capacity=st.integers(2, 16), steps=st.lists(STEP, max_size=40))
def test_any_interleaving_returns_whole_records_in_order_and_counts_the_rest(capacity, steps):
    mem = ring.create(capacity)
    try:
        writer, reader = ring.RingWriter(mem), ring.RingReader(mem)
        last, k = -1, 0
        for op, arg in steps:
            if op == 'write':
                for _ in range(arg):
                    push(writer, k)
                    k += 1
            elif op == 'read':
                last = check_records(reader.read(arg), last)
            else:  # the slot of record k + arg is being overwritten while a reader copies
                i = (reader.next + arg) % capacity
                before = int(mem.records['seq'][i])
                mem.records['seq'][i] = before + 1
                torn = reader.read()
                mem.records['seq'][i] = before
                last = check_records(torn, last)
                assert reader.torn <= reader.lost
        last = check_records(reader.read(), last)
        assert reader.taken + reader.lost == k == writer.written
        assert last == k - 1 or k == 0 or reader.lost > 0
    finally:
        mem.close()


def _reader(mem, pause_s, out):
    reader, last = ring.RingReader(mem), -1
    stop_at = time.monotonic() + 30.0
    while time.monotonic() < stop_at:
        if pause_s:
            time.sleep(pause_s)
        last = check_records(reader.read(), last)
        if int(mem.header['written'][0]) == out['total'] and reader.next == out['total']:
            break
    out[pause_s] = (reader.taken, reader.lost)


@pytest.mark.slow
@settings(max_examples=5, deadline=None)
@given(capacity=st.sampled_from([4, 64, 1024]), pauses=st.lists(
    st.sampled_from([0.0, 0.0001, 0.002]), min_size=1, max_size=3, unique=True))
def test_reader_threads_beside_a_writer_thread(capacity, pauses):
    mem = ring.create(capacity)
    try:
        total, out = 20000, {'total': 20000}
        readers = [threading.Thread(target=_reader, args=(mem, p, out)) for p in pauses]
        for t in readers:
            t.start()
        writer = ring.RingWriter(mem)
        for k in range(total):
            push(writer, k)
        for t in readers:
            t.join(60)
        for p in pauses:
            taken, lost = out[p]
            assert taken + lost == total and taken > 0
    finally:
        mem.close()


WRITER = '''
import sys, time
sys.path.insert(0, {repo!r})
from rotpend_ros.core.host import shm_ring as ring
sys.path.insert(0, {test!r})
from test_shm_ring import push
mem = ring.attach({name!r})
writer = ring.RingWriter(mem)
k = 0
push(writer, k)
k = 1
end = time.monotonic() + {seconds}
while time.monotonic() < end:
    push(writer, k)
    k += 1
print(k, flush=True)
mem.close()
'''


@pytest.mark.process
@settings(max_examples=2, deadline=None)
@given(capacity=st.sampled_from([8, 512]))
def test_a_writer_in_another_process_and_a_reader_that_stops_for_seconds(capacity):
    """Full-speed writer in a second process; a reader here that keeps up (it meets records
    being overwritten as it copies) and one that stops for 1.5 s: neither returns a torn
    record, and each accounts for every record as taken or lost."""
    mem, child = ring.create(capacity), None
    try:
        code = WRITER.format(repo=str(REPO), test=str(REPO / 'test'), name=mem.name,
                             seconds=2.5)
        child = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE,
                                 text=True)
        fast, slow = ring.RingReader(mem, from_start=False), None
        fast_start = fast.next
        last_fast = last_slow = -1
        while int(mem.header['written'][0]) == 0 and child.poll() is None:
            time.sleep(0.001)  # the writer's interpreter starts
        began = time.monotonic()
        while child.poll() is None:
            last_fast = check_records(fast.read(), last_fast)
            if slow is None and time.monotonic() - began > 0.3:
                slow = ring.RingReader(mem, from_start=False)
                paused_at = slow.next
                time.sleep(1.5)  # the stopped reader
                last_slow = check_records(slow.read(), last_slow)
                assert slow.lost > 0 and slow.taken <= capacity
        total = int(child.stdout.read().strip())
        assert child.wait() == 0
        check_records(fast.read(), last_fast)
        check_records(slow.read(), last_slow)
        assert int(mem.header['written'][0]) == total > 10 * capacity
        for reader, start in ((fast, fast_start), (slow, paused_at)):
            assert reader.next == total and reader.taken > 0
            assert reader.taken + reader.lost == total - start
        assert slow.lost >= total // 10  # 1.5 s of 2.5 s at full speed: overrun, counted
        print(f'\nring {capacity}: {total} records; reader keeping up took {fast.taken}, '
              f'lost {fast.lost} ({fast.torn} overwritten while it copied them); stopped '
              f'reader took {slow.taken}, lost {slow.lost}')
    finally:
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()
        mem.close()
