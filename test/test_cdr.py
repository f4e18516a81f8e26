"""core/messages/cdr.py against rclpy's own serialisation, byte for byte, both ways."""
import math
import random
import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rotpend_ros.core.messages.cdr import (CdrError, decode_float64, decode_joint_state,
                                           encode_float64, JointStateDecoder, JointStateEncoder)

pytestmark = pytest.mark.unit

RIGS = [['arm', 'pendulum'], ['arm', 'pendulum1', 'pendulum2'], ['arm', 'inner', 'outer']]


def joint_state(names, frame_id, sec, nanosec, pos, vel, eff):
    msg = JointState(name=list(names), position=list(pos), velocity=list(vel),
                     effort=list(eff))
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def random_values(rng, n):
    return [rng.uniform(-1e3, 1e3) for _ in range(n)]


@pytest.mark.parametrize('names', RIGS + [['a'], ['joint_with_a_long_name_x', 'b' * 7]])
@pytest.mark.parametrize('frame_id', ['', 'base_link', 'xyz'])
def test_encoder_equals_rclpy_byte_for_byte(names, frame_id):
    rng = random.Random(7)
    enc = JointStateEncoder(names, frame_id)
    for _ in range(50):
        sec, nanosec = rng.randrange(-2**31, 2**31), rng.randrange(0, 10**9)
        values = [random_values(rng, len(names)) for _ in range(3)]
        msg = joint_state(names, frame_id, sec, nanosec, *values)
        expected, got = serialize_message(msg), enc.encode(sec, nanosec, *values)
        assert len(got) == len(expected) == enc.size
        # rclpy leaves alignment padding as its buffer held it: every other byte is equal
        differ = [i for i, (a, b) in enumerate(zip(got, expected)) if a != b]
        assert set(differ) <= set(enc.padding)
        assert all(got[i] == 0 for i in enc.padding)
        assert deserialize_message(got, JointState) == msg


@pytest.mark.parametrize('names', RIGS)
def test_decoders_equal_rclpy_deserialisation(names):
    rng = random.Random(3)
    fast = JointStateDecoder()
    for k in range(50):
        values = [random_values(rng, len(names)) for _ in range(3)]
        data = serialize_message(joint_state(names, 'f' * (k % 3), k, 1000 * k, *values))
        ref = deserialize_message(data, JointState)
        for got in (decode_joint_state(data), fast.decode(data)):
            assert (got.sec, got.nanosec) == (ref.header.stamp.sec, ref.header.stamp.nanosec)
            assert got.frame_id == ref.header.frame_id and list(got.name) == list(ref.name)
            assert list(got.position) == list(ref.position)
            assert list(got.velocity) == list(ref.velocity)
            assert list(got.effort) == list(ref.effort)


def test_decoder_takes_any_layout_a_tool_publishes():
    """Names in another order, arrays missing or of other lengths, NaN: read as sent."""
    cases = [
        joint_state(['pendulum', 'arm'], '', 1, 2, [1.0, 2.0], [3.0, 4.0], []),
        joint_state(['arm', 'pendulum'], '', 1, 2, [1.0, 2.0], [], []),
        joint_state(['arm', 'pendulum'], '', 1, 2, [1.0], [math.nan, 2.0], [0.0, 0.0, 1.0]),
        joint_state([], '', 0, 0, [], [], []),
    ]
    fast = JointStateDecoder()
    for msg in cases + cases[::-1]:
        got = fast.decode(serialize_message(msg))
        assert list(got.name) == list(msg.name)
        assert list(got.position) == list(msg.position)
        assert len(got.velocity) == len(msg.velocity)
        assert [v for v in got.velocity if v == v] == [v for v in msg.velocity if v == v]
        assert list(got.effort) == list(msg.effort)


def test_big_endian_cdr_is_read_too():
    data = (b'\x00\x00\x00\x00' + struct.pack('>iI', 5, 6) + struct.pack('>I', 1) + b'\x00'
            + b'\x00' * 3 + struct.pack('>I', 1) + struct.pack('>I', 4) + b'arm\x00'
            + struct.pack('>I', 1) + struct.pack('>d', 1.5)  # at 32 after the header: aligned
            + struct.pack('>I', 0) + struct.pack('>I', 0))
    got = decode_joint_state(data)
    assert (got.sec, got.nanosec, got.name, got.position, got.velocity) == \
        (5, 6, ('arm',), (1.5,), ())
    assert decode_float64(b'\x00\x00\x00\x00' + struct.pack('>d', -2.5)) == -2.5


def test_float64_both_ways():
    for v in (0.0, -1.25, 1e300, math.inf):
        assert encode_float64(v) == serialize_message(Float64(data=v))
        assert decode_float64(serialize_message(Float64(data=v))) == v


@pytest.mark.parametrize('cut', [0, 3, 4, 11, 20, 40, 60])
def test_malformed_bytes_are_refused_never_crash(cut):
    good = serialize_message(joint_state(RIGS[0], '', 1, 2, [1.0, 2.0], [3.0, 4.0], [0.0, 0.0]))
    with pytest.raises(CdrError):
        JointStateDecoder().decode(good[:cut])
    with pytest.raises(CdrError):
        decode_float64(good[:min(cut, 11)])


def test_malformed_counts_and_strings_are_refused():
    good = bytearray(serialize_message(joint_state(RIGS[0], '', 1, 2, [1.0, 2.0], [3.0, 4.0],
                                                   [0.0, 0.0])))
    huge = bytearray(good)
    huge[20:24] = struct.pack('<I', 10**9)  # the name count
    no_nul = bytearray(good)
    no_nul[12:16] = struct.pack('<I', 0)  # a frame id of length 0: no NUL
    not_cdr = b'\x07\x01\x00\x00' + bytes(good[4:])
    for bad in (huge, no_nul, not_cdr):
        with pytest.raises(CdrError):
            decode_joint_state(bytes(bad))
