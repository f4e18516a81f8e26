"""Hardware counter model: quantisation, wrap-around, unwrapping and calibration."""
import math
import random

from hypothesis import given, settings, strategies as st
import pytest

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.measure.encoder import CounterUnwrapper, EncoderChannel, rest_positions
from repo_paths import CONFIG
from rotpend_ros.core.wrapping import wrap_delta

WIDTHS = (8, 16, 24, 32)


@pytest.mark.unit
def test_register_holds_quantised_signed_offset_wrapped_count():
    ch = EncoderChannel(counts_per_rev=2048, counter_bits=16, sign=-1, offset_counts=100)
    step = 2 * math.pi / 2048
    assert ch.angle_to_counter(0.0) == 100
    assert ch.angle_to_counter(2.6 * step) == 100 - 3  # round(-2.6) = -3
    assert ch.angle_to_counter(2.4 * step) == 100 - 2
    assert ch.angle_to_counter(200 * step) == (100 - 200) % 65536 == 65436
    assert ch.angle_to_counter(-40 * 2 * math.pi) == (100 + 40 * 2048) % 65536


@pytest.mark.unit
@pytest.mark.parametrize('bits', WIDTHS)
@pytest.mark.parametrize('sign', (1, -1))
def test_unwrap_many_revolutions_both_directions(bits, sign):
    """A walk of random steps (< half the range) crosses the wrap many times both ways."""
    ch = EncoderChannel(counts_per_rev=2048, counter_bits=bits, sign=sign, offset_counts=7)
    unwrapper = CounterUnwrapper(ch)
    rng = random.Random(bits * sign)
    half = 1 << (bits - 1)
    count = 7
    wraps = 0
    for i in range(4000):
        # Runs of the same direction, so the counter passes its range many times either way.
        direction = 1 if (i // 500) % 2 == 0 else -1
        step = direction * rng.randrange(0, min(half, 3000))
        wraps += (count + step) // ch.modulus != count // ch.modulus
        count += step
        assert unwrapper.update(count % ch.modulus) == count
    assert wraps >= (20 if bits == 8 else 0)
    assert unwrapper.max_step < half


@pytest.mark.unit
def test_unwrap_crosses_32_bit_wrap_many_times():
    ch = EncoderChannel(counter_bits=32)
    unwrapper = CounterUnwrapper(ch)
    step = (1 << 31) - 1  # largest step the unwrapper must handle
    for direction in (1, -1):
        count = unwrapper.update(0) if unwrapper.count is None else unwrapper.count
        for _ in range(40):  # 20 full counter ranges
            count += direction * step
            assert unwrapper.update(count % ch.modulus) == count


@pytest.mark.unit
def test_half_range_step_is_ambiguous_and_read_backwards():
    unwrapper = CounterUnwrapper(EncoderChannel(counter_bits=8))
    unwrapper.update(0)
    assert unwrapper.update(128) == -128


@pytest.mark.unit
@settings(max_examples=300, deadline=None)
@given(bits=st.sampled_from(WIDTHS), sign=st.sampled_from((1, -1)),
       offset=st.integers(0, 2**32), cpr=st.sampled_from((360, 2048, 4096)),
       angles=st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=30))
def test_round_trip_angle_counter_unwrapped_equals_quantised(bits, sign, offset, cpr, angles):
    ch = EncoderChannel(counts_per_rev=cpr, counter_bits=bits, sign=sign, offset_counts=offset)
    unwrapper = CounterUnwrapper(ch)
    previous = 0.0
    for angle in angles:
        # Walk there in steps below half the counter range, as a sampled encoder would.
        n = 1 + int(abs(angle - previous) / ch.step_rad / (ch.modulus / 4))
        for k in range(1, n):
            unwrapper.update(ch.angle_to_counter(previous + (angle - previous) * k / n))
        unwrapper.update(ch.angle_to_counter(angle))
        assert unwrapper.angle == pytest.approx(ch.quantise(angle), abs=1e-9)
        assert abs(unwrapper.angle - angle) < ch.step_rad * (1 + 1e-9)
        previous = angle


@pytest.mark.unit
@pytest.mark.parametrize('bits', WIDTHS)
def test_calibrate_pendulum_hanging_maps_to_pi(bits):
    ch = EncoderChannel(counter_bits=bits, sign=-1, offset_counts=12345)
    pendulum = CounterUnwrapper(ch)
    raw = ch.angle_to_counter(1.0)  # arbitrary power-up position
    pendulum.calibrate(raw, math.pi)
    assert pendulum.angle == pytest.approx(math.pi)
    moved = ch.angle_to_counter(1.0 - 0.25)
    assert wrap_delta(moved, raw, bits) > 0  # sign -1: the register counts up ...
    pendulum.update(moved)
    assert pendulum.angle == pytest.approx(math.pi - 0.25, abs=ch.step_rad)  # ... angle down


@pytest.mark.unit
def test_calibrate_arm_zero_after_motion():
    ch = EncoderChannel(counter_bits=8)  # half range 128 counts = 0.39 rad
    arm = CounterUnwrapper(ch)
    for angle in (0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1, 2.4, 2.7, 3.0):
        arm.update(ch.angle_to_counter(angle))
    arm.calibrate(ch.angle_to_counter(3.0), 0.0)
    arm.update(ch.angle_to_counter(3.3))
    assert arm.angle == pytest.approx(0.3, abs=ch.step_rad)


@pytest.mark.unit
def test_angle_is_nan_before_first_reading_and_bad_raw_refused():
    unwrapper = CounterUnwrapper(EncoderChannel(counter_bits=8))
    assert math.isnan(unwrapper.angle)
    for raw in (-1, 256, 1.5):
        with pytest.raises(ValueError):
            unwrapper.update(raw)


@pytest.mark.unit
@pytest.mark.parametrize('kwargs', [{'counts_per_rev': 0}, {'counter_bits': 0},
                                    {'counter_bits': 65}, {'sign': 0}])
def test_channel_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        EncoderChannel(**kwargs)


@pytest.mark.unit
@given(new=st.integers(), old=st.integers(), bits=st.integers(1, 40))
def test_wrap_delta_is_the_centred_residue(new, old, bits):
    delta = wrap_delta(new, old, bits)
    assert -(1 << (bits - 1)) <= delta < (1 << (bits - 1))
    assert (delta - (new - old)) % (1 << bits) == 0


@pytest.mark.slow
def test_simulator_and_emulator_read_the_same_counts_for_the_same_angles():
    """One encoder model: the simulator's published angle and the emulator's register agree
    count for count (emulator counters with signs and power-up offsets, read relative to the
    start-up calibration at rest, as the driver reads them)."""
    cfg = RigConfig.from_file(CONFIG / 'double_serial.yaml', {
        'driver.signs': [1.0, -1.0, 1.0], 'emulator.counter_offsets': [100.0, 65000.0, 7.0]})
    sim = cfg.plant_simulator()
    emu = cfg.device_emulator()
    n = 3
    rest = rest_positions(n)
    rest_registers = [ch.angle_to_counter(r) for ch, r in zip(emu.channels, rest)]
    step = emu.channels[0].step_rad
    rng = np.random.default_rng(3)
    seen = set()
    for k in range(2000):
        angles = rest + rng.uniform(-12.0, 12.0, n)
        if k % 3 == 0:  # near half a count, where floor and round differ
            angles = rest + (np.round(rng.uniform(-3000, 3000, n)) + 0.5 + 1e-6
                             * rng.choice([-1, 1], n)) * step
        sim_counts = np.round((sim.estimator.measure(angles) - rest) / step).astype(int)
        emu.sim.x[:n] = angles
        fb = emu.tick(float(k) * emu.dt)
        emu_counts = [ch.sign * wrap_delta(raw, ref, ch.counter_bits)
                      for ch, raw, ref in zip(emu.channels, fb.counts, rest_registers)]
        assert list(sim_counts) == emu_counts, angles
        seen.update(emu_counts)
    assert len(seen) > 1000  # the angles really spread over many counts
