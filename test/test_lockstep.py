"""simulator_node's pacing state machine and the JointState builder, without ROS."""

import numpy as np
import pytest

from repo_paths import CONFIG
from rotpend_ros.core.studies.closed_loop import run_closed_loop
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.messages.cdr import JointStateDecoder, JointStateEncoder
from rotpend_ros.core.measure.joint_map import JointMap
from rotpend_ros.core.sim.lockstep import SimulatorLoop

pytestmark = pytest.mark.unit

CFG = RigConfig.from_file(CONFIG / 'furuta.yaml', {
    'simulator.initial_state': [0.0, 0.3, 0.0, 0.0]})
TIMEOUT = 0.05


def make_loop(lockstep: bool = True) -> SimulatorLoop:
    return SimulatorLoop(CFG.plant_simulator(), lockstep, TIMEOUT)


def test_lockstep_holds_the_start_until_the_first_command():
    loop = make_loop()
    first = loop.start(0.0)
    assert first.t == 0.0
    assert loop.watch(0.01) is None  # within the timeout: wait
    again = loop.watch(0.06)  # no command yet: the same sample again, not a step
    assert again.t == 0.0 and np.array_equal(again.position, first.position)
    assert loop.lockstep_timeouts == 0 and loop.sim.steps == 0
    nxt = loop.on_command(1.0, 0.07)
    assert nxt.t == pytest.approx(CFG.dt) and loop.sim.steps == 1
    assert loop.round_trips[-1] == pytest.approx(0.01)


def test_lockstep_a_timeout_steps_with_the_last_command():
    loop = make_loop()
    loop.start(0.0)
    assert loop.on_command(2.0, 0.001).t == pytest.approx(CFG.dt)  # answers sample 0
    assert loop.watch(0.001 + TIMEOUT / 2) is None
    late = loop.watch(0.002 + TIMEOUT)  # sample 1 got no answer: advance anyway
    assert late.t == pytest.approx(2 * CFG.dt) and loop.lockstep_timeouts == 1
    assert loop.sim.applied == 2.0  # one sample of command delay: the step-1 command acts
    assert loop.on_command(3.0, 0.003 + TIMEOUT).t == pytest.approx(3 * CFG.dt)
    assert loop.sim.applied == 2.0 and loop.commands_received == 2


def test_lockstep_refuses_nan_and_counts_it():
    loop = make_loop()
    loop.start(0.0)
    loop.on_command(float('nan'), 0.001)
    assert loop.sim.commands_rejected == 1 and loop.command == 0.0


def test_real_time_steps_on_ticks_only():
    loop = make_loop(lockstep=False)
    assert loop.start(0.0) is None
    [s] = loop.tick(0.002)
    assert s.t == pytest.approx(CFG.dt)
    assert loop.on_command(1.0, 0.0025) is None and loop.sim.steps == 1
    assert loop.on_command(1.5, 0.0030) is None  # a second answer to the same sample
    assert list(loop.round_trips) == [pytest.approx(0.0005)] and loop.commands_received == 2
    assert loop.watch(1.0) is None  # no lockstep watch in real time
    for k in range(2, 12):
        loop.tick(0.002 * k)
    assert loop.achieved_rate() == pytest.approx(500.0)


def test_real_time_deadlines_absorb_jitter_and_late_ticks_cost_samples_not_time():
    loop, dt = make_loop(lockstep=False), CFG.dt
    rng = np.random.default_rng(1)
    start = 10.0
    for k in range(200):  # ticks up to 0.45 period early or late: one sample each
        now = start + k * dt + (rng.uniform(-0.45, 0.45) * dt if k else 0.0)  # k = 0: epoch
        samples = loop.tick(now)
        assert len(samples) == 1
        # stamped with the time it was due: never in the future, never a period old
        assert now - dt < loop.wall_time_of(samples[0].t) <= now
    assert loop.late_ticks == 0 and loop.sim.steps == 200
    now = start + 210 * dt  # the ticks of 200-209 missed (a loaded host): 210 takes theirs
    burst = loop.tick(now)
    assert len(burst) == 11 and loop.late_ticks == 1 and loop.samples_caught_up == 10
    # plant time kept up with the wall clock: within one period of it
    assert abs(loop.wall_time_of(loop.sim.t) - (now - 0.5 * dt)) < dt
    assert [b.t for b in burst] == pytest.approx([(201 + i) * dt for i in range(11)])
    assert loop.tick(now + 0.2 * dt) == []  # early: nothing due yet
    stalled = now + 10.0  # a suspended process: not 5000 samples in one burst
    assert len(loop.tick(stalled)) == 1 and loop.resyncs == 1
    assert len(loop.tick(stalled + dt)) == 1


def test_real_time_factor_scales_the_deadlines_and_reset_restarts_them():
    loop = SimulatorLoop(CFG.plant_simulator(), False, TIMEOUT, realtime_factor=2.0)
    for k in range(10):
        loop.tick(k * CFG.dt / 2.0)
    assert loop.sim.steps == 10 and loop.late_ticks == 0
    loop.reset(CFG.initial_state())
    [s] = loop.tick(100.0)  # deadlines restart: one sample, plant time from zero
    assert s.t == pytest.approx(CFG.dt) and loop.resyncs == 0


def test_lockstep_with_a_controller_is_the_core_closed_loop_sample_for_sample():
    """What the DDS lockstep test checks across processes, here in one: the loop driven by
    its own samples' commands equals run_closed_loop."""
    ctrl = CFG.controller_core()
    ctrl.enable(True)
    reference = run_closed_loop(CFG.plant_simulator(), ctrl, 0.5).arrays()
    ctrl = CFG.controller_core()
    ctrl.enable(True)
    loop = make_loop()
    s, now, got = loop.start(0.0), 0.0, []
    for _ in range(len(reference['t'])):
        got.append(np.concatenate([s.position, s.velocity]))
        now += 1e-4
        s = loop.on_command(ctrl.update(got[-1], CFG.dt), now)
    np.testing.assert_array_equal(np.asarray(got), reference['measured'])


def test_joint_state_is_built_from_a_sample_and_reads_back():
    loop = make_loop()
    s = loop.start(0.0)
    encoder = JointStateEncoder(['arm', 'pendulum'])
    data = encoder.encode(3, 4, s.position, s.velocity, s.effort)
    msg = JointStateDecoder().decode(data)
    assert (msg.sec, msg.nanosec, msg.name) == (3, 4, ('arm', 'pendulum'))
    assert msg.effort == tuple(s.effort)
    x = JointMap(['arm', 'pendulum']).state(msg)
    np.testing.assert_array_equal(x, np.concatenate([s.position, s.velocity]))
