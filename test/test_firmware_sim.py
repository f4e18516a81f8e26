"""Firmware in the loop: the very .elf that would be flashed, under simavr, in simulated time.

The plant is driven by the firmware's PWM/enable pins read back as the amplifier input, its
angles drive the encoder interrupt pins, and the host (DriverCore + the controller core)
answers the Feedback on the UART (rotpend_ros/testing/firmware_sim.py). The Debian packages
come from `make firmware-deps`, which .ci/run calls before the tests.
"""
import dataclasses
import math
import random
import subprocess

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.wire import (
    Command, encode_serial, Feedback, Heartbeat, SerialFrameDecoder, SetpointMode, Status,
    SYNC)
from rotpend_ros.core.wire.serial_codec import crc16_ccitt_false
from rotpend_ros.testing.firmware_sim import (
    build, BYTE_NS, FirmwareRig, FirmwareSim, FirmwareSimError, timing_budget)
from rotpend_ros.ros.paths import config_file

pytestmark = pytest.mark.process  # builds the firmware (gcc) and runs it as a child

WATCHDOG_S = 0.1
#: the real rig as driver_node reads it: the rig's file, then what its hardware adds
HARDWARE_SET = [config_file('furuta.yaml'), config_file('furuta_rig.yaml')]
FUZZ_FRAMES = 10_000


@pytest.fixture(scope='module')
def build_dir(tmp_path_factory):
    """One build directory for the module: each configuration its own .elf, one harness."""
    return tmp_path_factory.mktemp('fw')


@pytest.fixture(scope='module')
def fw(build_dir):
    return build(build_dir)


@pytest.fixture
def rig(fw):
    cfg = RigConfig.from_files(HARDWARE_SET)
    with FirmwareRig(cfg, fw) as loop:
        yield loop


POWER_UP_S = 0.001  # the firmware sets its pins up (output off) within this


def falling_edges(loop: FirmwareRig, pin: str) -> list[float]:
    """Times (s) a pin went low after the power-up set-up."""
    return [t * 1e-9 for r in loop.reports for t, name, v in r.pins
            if name == pin and v == 0 and t * 1e-9 > POWER_UP_S]


def rising_edges(loop: FirmwareRig, pin: str) -> list[float]:
    """Times (s) a pin went high."""
    return [t * 1e-9 for r in loop.reports for t, name, v in r.pins if name == pin and v == 1]


def balanced(loop: FirmwareRig) -> bool:
    return (loop.controller.mode.name == 'BALANCE'
            and abs(math.remainder(float(loop.x[1]), 2 * math.pi)) < math.radians(2))


def assert_streamed_without_reset(feedback: list[tuple[float, Feedback]], period_us: int):
    seqs = [fb.seq for _, fb in feedback]
    stamps = [fb.timestamp_us for _, fb in feedback]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # one per sample, none lost
    assert all(b - a == period_us for a, b in zip(stamps, stamps[1:]))


@pytest.mark.parametrize('settings', [dict(CHANNELS=3, COUNTER_BITS=32, SAMPLE_HZ=1000),
                                      dict(SETPOINT_MODE=1, COUNTER_BITS=12)], ids=str)
def test_firmware_builds_in_other_configurations(build_dir, settings):
    build_ = build(build_dir, **settings)
    assert build_.elf.stat().st_size > 0 and build_.elf.with_suffix('.hex').exists()


def test_calibrates_at_rest_and_refuses_to_drive_until_enabled(rig):
    rest = rig.core.params.calibration_rest_s
    rig.run_for(rest + 0.06)
    t0, first = rig.feedback[0]
    # Streamed unasked from power-up, seq 0 first; the host calibrates once the counts have
    # stayed still for the rest window.
    assert first.seq == 0 and first.counts == (0, 0) and first.status == Status(0)
    assert_streamed_without_reset(rig.feedback, 2000)
    assert len(rig.feedback) >= (rest + 0.056) / 0.002
    assert rig.core.calibrated and rig.core.counters.calibrations == 1
    assert rig.core.last_sample.position == pytest.approx([0.0, math.pi], abs=1e-9)
    # Disarmed: the host sent ENABLE=0 Commands every 20 ms, the output stage stayed off.
    assert len(rig.tx_log) >= 2 and rising_edges(rig, 'en') == []
    rig.sim.tx(encode_serial(Heartbeat(100)))  # a Heartbeat never arms
    rig.run_for(0.01)
    assert rising_edges(rig, 'en') == [] and rig.amp.setpoint == 0
    assert rig.sim.device_counters()['heartbeats'] == 1
    t_enable = rig.t
    assert rig.enable(True)[0]
    rig.run_for(0.01)
    on = rising_edges(rig, 'en')
    assert len(on) == 1 and t_enable < on[0] < t_enable + 0.001  # armed as the Command lands
    assert rig.feedback[-1][1].status == Status.ENABLED


def test_watchdog_trips_within_its_timeout_on_the_pins(rig):
    assert rig.run_for(1.0, until=lambda: rig.core.calibrated)
    assert rig.enable(True)[0]
    rig.run_for(0.2)
    assert rig.amp.enabled
    rig.host_alive = False  # the host dies: nothing more on the UART
    t_sent, size = rig.tx_log[-1]  # the host's last frame went on the line at t_sent
    rig.run_for(0.15)
    off = falling_edges(rig, 'en')
    assert len(off) == 1
    trip = off[0] - t_sent
    # Not before the timeout after the frame is in (size bytes), nor much after it.
    assert WATCHDOG_S + size * BYTE_NS * 1e-9 * 0.5 < trip < WATCHDOG_S + 0.0005, trip
    # The output is at zero with the enable pin, and the status says why.
    assert rig.amp.setpoint == 0
    assert rig.feedback[-1][1].status == Status.WATCHDOG
    counters = rig.sim.device_counters()
    assert counters['watchdog_trips'] == 1
    # The host comes back: a Heartbeat clears WATCHDOG but does not re-arm.
    rig.host_alive = True
    rig.sim.tx(encode_serial(Heartbeat(500)))  # a host that only sends Heartbeats
    rig.run_for(0.01)
    assert rig.feedback[-1][1].status == Status(0) and not rig.amp.enabled
    assert rising_edges(rig, 'en') == [rising_edges(rig, 'en')[0]]


def test_amp_fault_input_zeroes_the_output(rig):
    assert rig.run_for(1.0, until=lambda: rig.core.calibrated)
    assert rig.enable(True)[0]
    rig.run_for(0.05)
    assert rig.amp.enabled
    rig.sim.fault(True)
    t_fault = rig.t
    rig.run_for(0.01)
    off = falling_edges(rig, 'en')
    assert len(off) == 1 and off[0] - t_fault < 0.0002
    assert any(fb.status & Status.AMP_FAULT for _, fb in rig.feedback[-3:])
    assert rig.core.faults  # the host latched DEVICE_FAULT


def test_setpoint_scaling_on_the_pwm_pin(fw):
    """Current mode: 50 % duty is 0 mA, full scale is 0 % / 100 % (README)."""
    with FirmwareSim(fw, count_isr=False) as sim:
        sim.run(3000)
        levels = {}
        for k, setpoint in enumerate((5000, -10000, 10000, -1)):
            sim.tx(encode_serial(Command(k + 1, True, setpoint)))
            report = sim.run(2500)  # a set-point acts from the next sample instant
            levels[setpoint] = report.ocr[-1][1]
        assert levels == {5000: 600, -10000: 0, 10000: 800, -1: 400}


def fuzz_stream(rng: random.Random, frames: int) -> bytes:
    """Corrupted host frames, random bytes and good-CRC frames the firmware must refuse;
    nothing in it may arm the output (the base messages are Heartbeats and disables)."""
    parts = []
    for k in range(frames):
        kind = rng.randrange(8)
        if kind == 0:
            body = bytes([rng.choice((0x05, 0x81, 0xFD))]) + (900).to_bytes(2, 'little')
            head = bytes([1, 2, 3]) + k.to_bytes(2, 'little') + body  # reserved bits + ENABLE
            parts.append(SYNC + head + crc16_ccitt_false(head).to_bytes(2, 'little'))
        elif kind == 1:  # ENABLE with a set-point beyond the 10 A full scale
            parts.append(encode_serial(Command(k & 0xFFFF, True, rng.choice((10001, -32768)))))
        elif kind == 2:
            parts.append(rng.randbytes(rng.randrange(1, 30)))
        else:
            msg = Heartbeat(k & 0xFFFF) if kind == 3 else Command(k & 0xFFFF, False, 0)
            data = bytearray(encode_serial(msg))
            i = rng.randrange(len(data))
            choice = rng.randrange(4)
            if choice == 0:
                data[i] ^= 1 << rng.randrange(8)
            elif choice == 1:
                del data[max(i, 1):]
            elif choice == 2:
                data[i:i] = SYNC + bytes([1, rng.randrange(256)])
            parts.append(bytes(data))
    return b''.join(parts)


def test_fuzz_on_the_uart_then_a_normal_swing_up_and_balance(rig):
    """10 000 garbage, truncated and refused frames: no reset, no hang, never armed; then it
    swings up and balances. Also a resync check: a driving Command right after garbage."""
    rng = random.Random(13)
    noise = fuzz_stream(rng, FUZZ_FRAMES)
    rig.inject(noise)
    # At 25 % of the line rate (what the MCU decodes while the noise is frame-like; beyond,
    # its receive ring overflows and drops bytes, counted), with the host keeping alive.
    while rig.noise:
        rig.idle_for(0.5)
    rig.idle_for(0.05)
    counters = rig.sim.device_counters()
    assert rising_edges(rig, 'en') == []  # nothing in the noise armed the output
    assert counters['rx_overflows'] == 0
    assert counters['bytes_in'] >= len(noise)
    assert 0 <= counters['samples'] - len(rig.feedback) <= 2  # the counters read right
    assert counters['refused_commands'] > 500 and counters['payload_errors'] > 500
    assert counters['crc_errors'] > 1000
    assert counters['commands'] + counters['heartbeats'] > 0
    assert_streamed_without_reset(rig.feedback, 2000)
    # Resync: garbage ending in a false sync, then the host's enable is still understood.
    rig.inject(rng.randbytes(200) + SYNC + b'\x01\x02\x30')
    rig.run_for(0.05)
    assert rig.enable(True)[0]
    assert rig.run_for(5.0, until=lambda: balanced(rig)), rig.x
    t_up = rig.t
    rig.run_for(0.5)
    assert balanced(rig) and rig.core.state == 'armed'
    assert_streamed_without_reset(rig.feedback, 2000)
    print(f'balanced {t_up:.2f} s simulated after the fuzz; device counters {counters}')


def test_timing_budget_at_1khz(build_dir):
    fw = build(build_dir, SAMPLE_HZ=1000)
    budget = timing_budget(fw, seconds=0.3)
    print(budget)
    assert budget['sample_to_feedback_sent_us_max'] < 1000  # sent within its sample period
    assert 0 < budget['isr_load_percent'] < 50


def test_a_setpoint_acts_at_the_next_sample_instant_and_a_disable_at_once(fw):
    """The timing model (one sample of command delay): the output changes when the next
    Feedback is taken, not when the Command is decoded; turning off does not wait."""
    with FirmwareSim(fw, count_isr=False) as sim:
        sim.run(3000)
        t_tx = sim.t_ns
        sim.tx(encode_serial(Command(1, True, 5000)))
        report = sim.run(4000)
        t_on = report.ocr[0][0]
        # Sample instants: the timing probe rises in the sample interrupt.
        samples = [t for t, name, v in report.pins if name == 'probe' and v == 1]
        sample = min(t for t in samples if t >= t_tx + 150_000)  # after the Command is in
        # Applied with that sample (after its Feedback is queued: at most 163 us + the ring),
        # not when the Command was decoded (about t_tx + 150 us).
        assert sample < t_on <= sample + 300_000, (t_tx, t_on, samples)
        t_off = sim.t_ns
        sim.tx(encode_serial(Command(2, False, 0)))
        report = sim.run(1000)
        falls = [t for t, name, v in report.pins if name == 'en' and v == 0]
        assert falls and falls[0] - t_off < 500_000  # 12 bytes at 1 Mbaud, decoding, a Feedback


def test_duty_mode_pins(build_dir):
    fw = build(build_dir, SETPOINT_MODE=1)
    with FirmwareSim(fw, count_isr=False) as sim:
        sim.run(3000)
        sim.tx(encode_serial(Command(1, True, -16384, SetpointMode.DUTY_Q15)))
        report = sim.run(2500)
        pins = {name: v for _, name, v in sorted(report.pins)}
        assert report.ocr[-1][1] == 400 and pins['dir'] == 1 and pins['en'] == 1
        sim.tx(encode_serial(Command(2, False, -16384, SetpointMode.DUTY_Q15)))
        report = sim.run(1000)
        pins = {name: v for _, name, v in sorted(report.pins)}
        assert report.ocr[-1][1] == 0 and pins['en'] == 0


def test_serve_puts_the_simulated_rig_behind_a_serial_port(fw):
    """The demo's device process (make demo VIA=firmware): Feedback out of a pty, a Command
    in, and the exit summary as the last stdout line."""
    import json
    import os
    import select
    import subprocess
    import sys
    import time

    master, slave = os.openpty()
    try:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'rotpend_ros.testing.firmware_sim', '--serve',
             os.ttyname(slave), *sum((['--config', str(p)] for p in HARDWARE_SET), []),
             '--build', str(fw.elf.parent), '--duration', '0.4'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        decoder = SerialFrameDecoder(fw.wire)
        feedback = []
        sent = False
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:  # the other end closed
                    break
                feedback += [m for m in decoder.feed(data) if isinstance(m, Feedback)]
            if feedback and not sent:
                os.write(master, encode_serial(Command(1, False, 0)))
                sent = True
        out, err = proc.communicate(timeout=60)
        # what the firmware wrote before it exited and the loop above had not read yet
        while select.select([master], [], [], 0)[0]:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            feedback += [m for m in decoder.feed(data) if isinstance(m, Feedback)]
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary['simulated_s'] == pytest.approx(0.4, abs=0.002)
    assert summary['commands'] == 1 and summary['samples'] >= 195
    assert feedback[0].seq == 0 and len(feedback) >= 150
    assert summary['real_time_factor'] <= 1.05  # paced to real time at most


def test_disarmed_host_disables_a_device_found_driving(rig):
    """A stray enabling Command (another process on the port): the host sees ENABLED in the
    Feedback while it is disarmed and sends a disable at once (protocol host rule)."""
    rig.run_for(0.02)
    rig.sim.tx(encode_serial(Command(500, True, 2000)))
    t_stray = rig.t
    rig.run_for(0.02)
    on, off = rising_edges(rig, 'en'), falling_edges(rig, 'en')
    assert len(on) == 1 and len(off) == 1
    assert off[0] - on[0] < 0.003  # within a sample and the host's answer
    assert on[0] > t_stray and rig.feedback[-1][1].status == Status(0)


def test_a_bad_firmware_file_is_a_clear_error(fw, tmp_path):
    bad = tmp_path / 'bad.elf'
    bad.write_bytes(b'not an elf')
    broken = dataclasses.replace(fw, elf=bad)
    with pytest.raises(FirmwareSimError, match='bad.elf'):
        with FirmwareSim(broken, count_isr=False) as sim:
            sim.run(1000)
    # And the harness itself says so when it is handed the file.
    proc = subprocess.run([str(fw.harness), str(bad)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 2 and 'bad.elf' in proc.stderr


def test_three_encoders_in_the_loop(build_dir):
    """Serial double pendulum: N = 3 (encoder 2 on INT2/INT3), the full scale from its
    current limit; with every joint turning, the host reads each joint on its own channel."""
    from rotpend_ros.testing.firmware_sim import firmware_settings
    cfg = RigConfig.from_file(config_file('double_serial.yaml'))
    settings = firmware_settings(cfg)
    assert settings['CHANNELS'] == 3 and settings['CURRENT_FULL_SCALE_MA'] == 12000
    with FirmwareRig(cfg, build(build_dir, **settings)) as loop:
        assert loop.run_for(1.0, until=lambda: loop.core.calibrated)
        assert len(loop.feedback[0][1].counts) == 3
        start = loop.x[:3].copy()
        loop.x[3:] = [2.0, -3.0, 4.0]  # rad/s: every joint turning, each its own way
        loop.run_for(0.2)
        host = loop.core.last_sample.position
        assert np.all(np.abs(loop.x[:3] - start) > 0.2)
        # The last Feedback sampled up to a sample period (2 ms) before the plant's state
        # here, at a few rad/s; a swapped or reversed channel would be off by radians.
        speed = np.max(np.abs(loop.x[3:]))
        assert host == pytest.approx(loop.x[:3], abs=speed * 0.0025 + 2 * 2 * math.pi / 2048)
        assert loop.sim.device_counters()['quad_errors'] == 0


def test_no_count_lost_at_40k_counts_per_second_on_both_channels(fw):
    """Both encoders at 40 000 counts/s (20 rev/s, 120 rad/s: several times what a pendulum
    reaches) with Commands arriving: the Feedback counts are exact, no impossible step."""
    with FirmwareSim(fw, count_isr=False) as sim:
        sim.run(3000)
        decoder = SerialFrameDecoder(fw.wire)
        total = 0
        for k in range(20):
            total += 40
            sim.encoders([total, -total])
            sim.tx(encode_serial(Command(k + 1, False, 0)))
            decoder.feed(b''.join(d for _, _, d in sim.run(1000).uart))
        frames = [m for m in decoder.feed(b''.join(d for _, _, d in sim.run(5000).uart))
                  if isinstance(m, Feedback)]
        assert frames[-1].counts == (total, (-total) % 65536)
        assert sim.device_counters()['quad_errors'] == 0
