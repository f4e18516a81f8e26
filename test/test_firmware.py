"""Reference firmware (firmware/): the portable C protocol core, compiled on the host.

The C core is built with the machine's gcc (-std=c99 -Wall -Wextra -Werror) into a temporary
directory and driven through firmware/host/rp_host_test.c; every answer is compared with the
Python codec (rotpend_ros/core/wire) byte for byte: the golden frames of test_wire.py, random
messages of every wire configuration, and a fuzz stream of random and mutated frames whose
decoded messages and counters must equal SerialFrameDecoder's fed one byte at a time.
"""
import pathlib
import random
import shutil
import subprocess

import pytest

from rotpend_ros.core.wire import (
    Command, encode_serial, Feedback, Heartbeat, SerialFrameDecoder, SetpointMode, Status, SYNC,
    WireConfig)
from rotpend_ros.core.wire.serial_codec import crc16_ccitt_false

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / 'firmware'
pytestmark = pytest.mark.process  # builds the firmware (gcc) and runs it as a child
CONFIGS = [WireConfig(n, bits) for n in (2, 3) for bits in (8, 12, 16, 24, 32)]
FUZZ_FRAMES = 10_000
STAT_NAMES = ('bytes_in', 'bytes_accepted', 'bytes_discarded', 'frames_in', 'frames_ok',
              'messages', 'sync_errors', 'crc_errors', 'length_errors', 'version_errors',
              'unknown_type', 'payload_errors', 'truncated')
GOLDEN = {  # test_wire.py::test_golden_serial_frames
    'feedback': 'a55a01010b341215feff0d0c0b0a0201ffffca11',
    'command': 'a55a01020302010118fca079',
    'duty': 'a55a010203050002ff7f5e19',
    'heartbeat': 'a55a010300efbe1866',
}
WD_US = 100_000


@pytest.fixture(scope='module')
def host_program(tmp_path_factory):
    """Path of the host test program, compiled from firmware/ with warnings as errors."""
    gcc = shutil.which('gcc')
    assert gcc, 'gcc is needed to build the firmware host tests'
    exe = tmp_path_factory.mktemp('firmware') / 'rp_host_test'
    sources = [FIRMWARE / 'host' / 'rp_host_test.c', FIRMWARE / 'src' / 'rp_proto.c',
               FIRMWARE / 'src' / 'rp_device.c']
    cmd = [gcc, '-std=c99', '-pedantic', '-Wall', '-Wextra', '-Werror', '-O2',
           '-fsanitize=address,undefined', '-fno-sanitize-recover=all',
           f'-I{FIRMWARE / "src"}', '-o', str(exe), *map(str, sources)]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    return exe


def run(exe, script: str) -> list[list[str]]:
    """Run a command script; the answer lines of each command (a '.' line ends each)."""
    result = subprocess.run([str(exe)], input=script, capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    answers, current = [], []
    for line in result.stdout.splitlines():
        if line == '.':
            answers.append(current)
            current = []
        else:
            current.append(line)
    assert current == []
    return answers


def message_line(msg) -> str:
    """The host program's text for a decoded message."""
    if isinstance(msg, Heartbeat):
        return f'H {msg.seq}'
    if isinstance(msg, Command):
        flags = int(msg.enable) | (2 if msg.mode is SetpointMode.DUTY_Q15 else 0)
        return f'C {msg.seq} {flags} {msg.setpoint}'
    current = 'None' if msg.current_ma is None else str(msg.current_ma)
    counts = ' '.join(str(c) for c in msg.counts)
    return f'F {msg.seq} {int(msg.status)} {current} {msg.timestamp_us} {counts}'


def encode_line(msg) -> str:
    """The host program's command that encodes ``msg``."""
    if isinstance(msg, Heartbeat):
        return f'enchb {msg.seq}'
    if isinstance(msg, Command):
        flags = int(msg.enable) | (2 if msg.mode is SetpointMode.DUTY_Q15 else 0)
        return f'enccmd {msg.seq} {flags} {msg.setpoint}'
    has = int(msg.current_ma is not None)
    counts = ' '.join(str(c) for c in msg.counts)
    return (f'encfb {msg.seq} {int(msg.status)} {has} {msg.current_ma or 0} '
            f'{msg.timestamp_us} {counts}')


def random_message(rng: random.Random, wire: WireConfig):
    kind = rng.randrange(3)
    seq = rng.randrange(0x10000)
    if kind == 0:
        return Feedback(seq, tuple(rng.getrandbits(wire.counter_bits)
                                   for _ in range(wire.n_channels)),
                        Status(rng.randrange(16)),
                        rng.choice((None, rng.randrange(-32768, 32768))), rng.getrandbits(32))
    if kind == 1:
        mode = rng.choice(list(SetpointMode))
        lo = -32767 if mode is SetpointMode.DUTY_Q15 else -32768
        return Command(seq, rng.random() < 0.5, rng.randrange(lo, 32768), mode)
    return Heartbeat(seq)


def frame(kind: int, seq: int, body: bytes, version: int = 1) -> bytes:
    """A frame with a good CRC around any header and payload (for refusal cases)."""
    head = bytes([version, kind, len(body)]) + seq.to_bytes(2, 'little') + body
    return SYNC + head + crc16_ccitt_false(head).to_bytes(2, 'little')


def mutate(rng: random.Random, data: bytes, wire: WireConfig) -> bytes:
    """Random corruption of one frame, or a good-CRC frame the decoder must refuse."""
    data = bytearray(data)
    kind = rng.randrange(10)
    i = rng.randrange(len(data))
    if kind == 0:
        data[i] ^= 1 << rng.randrange(8)
    elif kind == 1:
        data.insert(i, rng.randrange(256))
    elif kind == 2:
        del data[i]
    elif kind == 3:
        del data[max(i, 1):]  # cut short
    elif kind == 4:
        data[i:i] = SYNC + bytes(rng.randrange(256) for _ in range(rng.randrange(6)))
    elif kind == 5:
        return rng.randbytes(rng.randrange(1, 30))
    elif kind == 6:  # good CRC, refused: reserved bits, duty -32768, wrong version/type/length
        choice = rng.randrange(5)
        if choice == 0:
            return frame(2, i, bytes([rng.choice((0x04, 0x80, 0xFC))]) + b'\x00\x00')
        if choice == 1:
            return frame(2, i, b'\x03\x00\x80')
        if choice == 2:
            return frame(3, i, b'', version=rng.choice((0, 2, 255)))
        if choice == 3:
            return frame(rng.choice((0, 4, 0x7F)), i, rng.randbytes(rng.randrange(8)))
        return frame(rng.randrange(1, 4), i, rng.randbytes(rng.randrange(1, 12)))
    elif kind == 7:  # Feedback with reserved status bits or a current without its flag
        body = bytes([rng.choice((0x20, 0x40, 0x80, 0x00))]) + b'\x05\x00' + bytes(
            4 + wire.n_channels * wire.count_bytes)
        return frame(1, i, body)
    elif kind == 8 and wire.counter_bits % 8:  # count beyond the counter width
        body = b'\x00' * 7 + b'\xff' * (wire.n_channels * wire.count_bytes)
        return frame(1, i, body)
    else:
        for _ in range(rng.randrange(2, 6)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    return bytes(data)


def python_decode(stream: bytes, wire: WireConfig) -> tuple[list[str], dict[str, int]]:
    """SerialFrameDecoder fed one byte at a time, as the firmware's UART delivers them."""
    decoder = SerialFrameDecoder(wire)
    lines = []
    for i in range(len(stream)):
        lines += [message_line(m) for m in decoder.feed(stream[i:i + 1])]
    stats = decoder.stats.as_dict()
    return lines, {name: stats[name] for name in STAT_NAMES}


def parse_stats(line: str) -> dict[str, int]:
    return {k: int(v) for k, v in (item.split('=') for item in line.split())}


# --- encoding ------------------------------------------------------------------------------

def test_builtin_golden_frames_and_crc_check_value(host_program):
    assert run(host_program, 'selftest\n') == [['ok']]


def test_golden_frames_match_the_python_codec(host_program):
    fb = Feedback(seq=0x1234, counts=(0x0102, 0xFFFF), current_ma=-2,
                  status=Status.ENABLED | Status.OVER_CURRENT, timestamp_us=0x0A0B0C0D)
    msgs = {'feedback': fb, 'command': Command(0x0102, True, -1000),
            'duty': Command(5, False, 32767, SetpointMode.DUTY_Q15),
            'heartbeat': Heartbeat(0xBEEF)}
    answers = run(host_program, ''.join(encode_line(m) + '\n' for m in msgs.values()))
    for (name, msg), answer in zip(msgs.items(), answers):
        assert answer == [GOLDEN[name]] == [encode_serial(msg).hex()], name
    # And the decoder turns the golden bytes back into the same messages.
    stream = ''.join(GOLDEN.values())
    assert run(host_program, f'feed {stream}\n')[0] == [message_line(m) for m in msgs.values()]


def test_crc_matches_python(host_program):
    rng = random.Random(3)
    blobs = [rng.randbytes(rng.randrange(1, 80)) for _ in range(200)]
    answers = run(host_program, ''.join(f'crc {b.hex()}\n' for b in blobs))
    assert [a[0] for a in answers] == [f'{crc16_ccitt_false(b):04x}' for b in blobs]


@pytest.mark.parametrize('wire', CONFIGS, ids=str)
def test_random_messages_encode_and_decode_like_python(host_program, wire):
    rng = random.Random(wire.n_channels * 100 + wire.counter_bits)
    msgs = [random_message(rng, wire) for _ in range(300)]
    stream = b''.join(encode_serial(m, wire) for m in msgs)
    script = f'wire {wire.n_channels} {wire.counter_bits}\n'
    script += ''.join(encode_line(m) + '\n' for m in msgs)
    script += f'feed {stream.hex()}\nstats\n'
    answers = run(host_program, script)
    assert [a[0] for a in answers[1:-2]] == [encode_serial(m, wire).hex() for m in msgs]
    assert answers[-2] == [message_line(m) for m in msgs]
    stats = parse_stats(answers[-1][0])
    assert stats['messages'] == len(msgs) and stats['bytes_discarded'] == 0


def test_encoder_refuses_a_count_beyond_the_width(host_program):
    answers = run(host_program, 'wire 2 12\nencfb 1 0 0 0 0 4096 0\nencfb 1 0 0 0 0 4095 0\n'
                  'encfb 1 16 0 0 0 1 1\n')
    assert answers[1] == ['refused'] and answers[3] == ['refused']
    assert answers[2] == [encode_serial(Feedback(1, (4095, 0)), WireConfig(2, 12)).hex()]


# --- decoding: fuzz against the Python decoder ---------------------------------------------

@pytest.mark.parametrize('wire', [WireConfig(2, 16), WireConfig(3, 12), WireConfig(3, 32)],
                         ids=str)
def test_fuzz_decoder_counts_match_python(host_program, wire):
    rng = random.Random(wire.counter_bits)
    parts = []
    for _ in range(FUZZ_FRAMES):
        data = encode_serial(random_message(rng, wire), wire)
        parts.append(mutate(rng, data, wire) if rng.random() < 0.6 else data)
    stream = b''.join(parts)
    want_lines, want_stats = python_decode(stream, wire)
    answers = run(host_program, f'wire {wire.n_channels} {wire.counter_bits}\n'
                  f'feed {stream.hex()}\nstats\n')
    assert answers[1] == want_lines
    assert parse_stats(answers[2][0]) == want_stats
    # The stream exercised every path of the decoder.
    for name in ('sync_errors', 'crc_errors', 'length_errors', 'version_errors',
                 'unknown_type', 'payload_errors', 'truncated'):
        assert want_stats[name] > 0, name
    assert want_stats['messages'] > FUZZ_FRAMES // 3


def test_fuzz_random_bytes_with_sync_patterns_match_python(host_program):
    rng = random.Random(99)
    wire = WireConfig(2, 16)
    chunks = []
    for _ in range(3000):
        chunk = rng.randbytes(rng.randrange(1, 40))
        if rng.random() < 0.3:
            chunk = SYNC + bytes([1, rng.randrange(1, 4), rng.randrange(64)]) + chunk
        chunks.append(chunk)
    stream = b''.join(chunks)
    want_lines, want_stats = python_decode(stream, wire)
    answers = run(host_program, f'feed {stream.hex()}\nstats\n')
    assert answers[0] == want_lines
    assert parse_stats(answers[1][0]) == want_stats
    assert want_stats['crc_errors'] + want_stats['length_errors'] > 500


def test_decoder_resyncs_after_garbage(host_program):
    good = encode_serial(Command(7, True, 100))
    stream = b'\x00\xa5\xa5\x5a\x01' + bytes(range(200)) + SYNC + b'\x01' + good
    answers = run(host_program, f'feed {stream.hex()}\nstats\n')
    assert answers[0] == ['C 7 1 100']
    assert parse_stats(answers[1][0])['bytes_accepted'] == len(good)


# --- device rules --------------------------------------------------------------------------

def cmd_hex(seq: int, enable: bool, setpoint: int, duty: bool = False) -> str:
    mode = SetpointMode.DUTY_Q15 if duty else SetpointMode.CURRENT_MA
    return encode_serial(Command(seq, enable, setpoint, mode)).hex()


def hb_hex(seq: int) -> str:
    return encode_serial(Heartbeat(seq)).hex()


def state(answer: list[str]) -> dict[str, int]:
    return parse_stats(answer[0])


def feedback_of(answer: list[str], wire: WireConfig = WireConfig()) -> Feedback:
    msgs = SerialFrameDecoder(wire).feed(bytes.fromhex(answer[0]))
    assert len(msgs) == 1 and isinstance(msgs[0], Feedback)
    return msgs[0]


def test_device_power_up_streams_feedback_with_the_output_off(host_program):
    answers = run(host_program, f'dev 0 10000 {WD_US}\nstate\nsample 0 5 70000\n'
                  'sample 2000 6 65535\nsample 4000 7 1\nstate\n')
    assert state(answers[1])['enabled'] == 0 and state(answers[1])['output'] == 0
    fbs = [feedback_of(a) for a in answers[2:5]]
    assert [f.seq for f in fbs] == [0, 1, 2]
    assert [f.timestamp_us for f in fbs] == [0, 2000, 4000]
    assert fbs[0].counts == (5, 70000 % 65536)  # counter registers wrap at the width
    assert all(f.status == Status(0) and f.current_ma is None for f in fbs)  # no WATCHDOG yet
    assert state(answers[5])['samples'] == 3


def test_device_enable_disable_and_heartbeat_rules(host_program):
    script = (f'dev 0 10000 {WD_US}\n'
              f'rx 100 {hb_hex(0)}\nstate\n'                 # a Heartbeat never arms
              f'rx 200 {cmd_hex(1, True, -500)}\nstate\n'    # ENABLE=1 drives at once
              f'rx 300 {hb_hex(2)}\nstate\n'                 # ... and a Heartbeat keeps it
              'sample 400 0 0\n'
              f'rx 500 {cmd_hex(3, False, 700)}\nstate\n')   # ENABLE=0 zeroes at once
    answers = run(host_program, script)
    assert (state(answers[2])['enabled'], state(answers[2])['output']) == (0, 0)
    assert state(answers[4])['output'] == -500 and state(answers[4])['status'] == 1
    assert state(answers[6])['output'] == -500
    assert feedback_of(answers[7]).status == Status.ENABLED
    final = state(answers[9])
    assert (final['enabled'], final['output'], final['status']) == (0, 0, 0)
    assert final['commands'] == 2 and final['heartbeats'] == 2


def test_device_watchdog_trips_after_its_timeout_and_rearms_only_on_enable(host_program):
    script = (f'dev 0 10000 {WD_US}\n'
              f'rx 1000 {cmd_hex(1, True, 300)}\n'
              f'poll {1000 + WD_US}\nstate\n'           # exactly the timeout: still driving
              f'poll {1001 + WD_US}\nstate\n'           # beyond it: tripped
              f'sample {2000 + WD_US} 0 0\n'
              f'rx {3000 + WD_US} {hb_hex(2)}\nstate\n'  # a Heartbeat clears WATCHDOG only
              f'rx {4000 + WD_US} {cmd_hex(3, True, 400)}\nstate\n')
    answers = run(host_program, script)
    assert state(answers[3])['output'] == 300
    tripped = state(answers[5])
    assert (tripped['enabled'], tripped['output'], tripped['status']) == (0, 0, 8)
    assert tripped['watchdog_trips'] == 1
    assert feedback_of(answers[6]).status == Status.WATCHDOG
    after_hb = state(answers[8])
    assert (after_hb['enabled'], after_hb['output'], after_hb['status']) == (0, 0, 0)
    rearmed = state(answers[10])
    assert (rearmed['output'], rearmed['status']) == (400, 1)


def test_device_watchdog_across_the_clock_wrap(host_program):
    t0 = 2**32 - 30_000
    answers = run(host_program, f'dev 0 10000 {WD_US}\nrx {t0} {cmd_hex(1, True, 5)}\n'
                  f'poll {(t0 + WD_US) % 2**32}\nstate\npoll {(t0 + WD_US + 1) % 2**32}\nstate\n')
    assert state(answers[3])['output'] == 5 and state(answers[5])['output'] == 0


def test_device_refuses_reserved_bits_and_out_of_range_setpoints(host_program):
    bad_flags = frame(2, 2, bytes([0x05]) + (900).to_bytes(2, 'little', signed=True)).hex()
    script = (f'dev 0 10000 {WD_US}\n'
              f'rx 0 {cmd_hex(1, True, 500)}\n'
              f'rx 50000 {bad_flags}\nstate\n'               # reserved bit: refused
              f'rx 60000 {cmd_hex(3, True, 10001)}\nstate\n'  # beyond full scale: refused
              f'rx 70000 {cmd_hex(4, True, -10001)}\nstate\n'
              f'poll {WD_US + 1}\nstate\n'                    # neither fed the watchdog
              f'rx 200000 {cmd_hex(5, True, -10000)}\nstate\n')  # full scale is accepted
    answers = run(host_program, script)
    for k in (3, 5, 7):
        assert state(answers[k])['output'] == 500 and state(answers[k])['enabled'] == 1
    assert state(answers[7])['refused'] == 2
    assert state(answers[9])['output'] == 0 and state(answers[9])['watchdog_trips'] == 1
    assert state(answers[11])['output'] == -10000


def test_duty_device_refuses_minus_32768_and_a_current_command(host_program):
    duty_min = frame(2, 2, bytes([0x03]) + (-32768).to_bytes(2, 'little', signed=True)).hex()
    script = (f'dev 1 32767 {WD_US}\n'
              f'rx 0 {cmd_hex(1, True, -32767, duty=True)}\nstate\n'
              f'rx 10 {duty_min}\nstate\n'
              f'rx 20 {cmd_hex(3, True, 100)}\nstate\n')  # current mode to a PWM amplifier
    answers = run(host_program, script)
    assert state(answers[2])['output'] == -32767
    assert state(answers[4])['output'] == -32767
    mismatch = state(answers[6])
    assert (mismatch['output'], mismatch['enabled'], mismatch['mode_errors']) == (0, 0, 1)


def test_device_amp_fault_zeroes_and_needs_a_new_enable(host_program):
    script = (f'dev 0 10000 {WD_US}\n'
              f'rx 0 {cmd_hex(1, True, 800)}\n'
              'fault 1\nstate\nsample 10 0 0\n'
              f'rx 20 {cmd_hex(2, True, 800)}\nstate\n'  # no arming while the fault is on
              'fault 0\nstate\n'
              f'rx 30 {cmd_hex(3, True, 800)}\nstate\n')
    answers = run(host_program, script)
    assert (state(answers[3])['output'], state(answers[3])['status']) == (0, 2)
    assert feedback_of(answers[4]).status == Status.AMP_FAULT
    assert state(answers[6])['output'] == 0
    assert (state(answers[8])['output'], state(answers[8])['status']) == (0, 0)
    assert (state(answers[10])['output'], state(answers[10])['status']) == (800, 1)


def test_device_resyncs_after_garbage_and_ignores_feedback_frames(host_program):
    rng = random.Random(5)
    garbage = rng.randbytes(300) + SYNC + b'\x01\x02\x30'
    fb = encode_serial(Feedback(9, (1, 2))).hex()
    answers = run(host_program, f'dev 0 10000 {WD_US}\nrx 0 {garbage.hex()}\n'
                  f'rx 10 {fb}\nrx 20 {cmd_hex(1, True, 42)}\nstate\n')
    final = state(answers[4])
    assert final['output'] == 42 and final['feedback_received'] == 1
