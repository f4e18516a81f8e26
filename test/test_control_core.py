"""Controller core without ROS: LQR design, supervisor, sensing and the closed loop."""
import copy
import math

import numpy as np
import pytest

from repo_paths import CONFIG as REPO_CONFIG
from rotpend_ros.core.studies.closed_loop import run_configured
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.lqr import LqrDesignError, design_lqr
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.control.swing_up import arm_torque_for_acceleration
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.measure.sensing import VelocityEstimator, quantise
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.wrapping import wrap_deg

CONFIG = REPO_CONFIG / 'furuta.yaml'


@pytest.fixture(scope='module')
def cfg_1khz():
    """Paper 001's scheme (the energy swing-up, the LQR on the measured states) at 1 kHz."""
    return RigConfig.from_files([CONFIG, REPO_CONFIG / 'controllers' / 'energy_lqr.yaml'],
                                {'timing.sample_rate_hz': 1000.0})


@pytest.mark.slow
def test_swing_up_and_balance_at_1khz_within_3s_for_10s(cfg_1khz):
    """1 kHz, +-10 V, 2048-count encoders, one sample of command delay, hanging at rest."""
    assert cfg_1khz.values['actuator.voltage_limit'] == 10.0
    assert cfg_1khz.values['sensing.counts_per_rev'] == 2048
    assert cfg_1khz.values['timing.command_delay_samples'] == 1
    a = run_configured(cfg_1khz, 13.0)
    s = summarise(a['t'], a['x'][:, :2], a['mode'], cfg_1khz.target(), 2.0, 10.0)
    assert s.time_to_settle_s is not None and s.time_to_settle_s < 3.0, s
    assert s.balanced and s.held_s >= 10.0, s
    assert np.max(np.abs(a['volts'])) <= 10.0


@pytest.mark.slow
def test_lqr_catches_a_small_tilt_and_holds_the_arm(cfg_1khz):
    x0 = np.array([0.2, math.radians(8.0), 0.0, 0.0])
    a = run_configured(cfg_1khz, 6.0, x0)
    assert set(a['mode']) == {'balance'}
    assert np.degrees(np.abs(a['x'][-1000:, 1])).max() < 1.0
    assert abs(a['x'][-1, 0]) < 0.1  # the arm reference ramps back toward 0


@pytest.mark.unit
def test_catch_keeps_the_arm_speed_in_the_reference_and_brakes_it_at_the_set_rate(cfg_1khz):
    core = cfg_1khz.controller_core()
    assert core.params.catch_arm_deceleration == 30.0
    core.enable(True)
    dt = cfg_1khz.dt
    caught = np.array([0.5, math.radians(10.0), 6.0, -0.5])  # fast arm inside the catch
    core.update(caught, dt)
    assert core.mode == Mode.BALANCE
    assert core.arm_reference_rate == pytest.approx(6.0 - 30.0 * dt)
    for _ in range(199):
        core.update(caught, dt)
    assert core.arm_reference_rate == pytest.approx(0.0)  # 6 rad/s braked in 0.2 s
    assert core.arm_reference == pytest.approx(0.5 + 0.6 - 0.5 * 0.2, abs=0.02)
    at_rest = cfg_1khz.with_values(controller__catch_arm_deceleration=0.0).controller_core()
    at_rest.enable(True)
    at_rest.update(caught, dt)
    assert at_rest.arm_reference_rate == 0.0  # the paper's catch: reference at rest


@pytest.mark.slow
@pytest.mark.parametrize('observer', [False, True])
def test_once_settled_the_balance_takes_the_settled_gains_and_a_slow_arm_return(
        cfg_1khz, observer):
    from rotpend_ros.core.compiled.control import FastSwitchingController
    cfg = cfg_1khz.with_values(controller__settled_q_weights=[200.0, 50.0, 30.0, 1.0],
                               controller__settled_after_s=0.5, controller__observer=observer,
                               controller__observer_coordinates='absolute')
    core = cfg.controller_core()
    assert core.settled_balance is not None
    assert core.settled_balance.k_state[0] != pytest.approx(core.balance.k_state[0])
    fast = FastSwitchingController.from_controller(cfg.controller_core())
    dt = cfg.dt
    for c in (core, fast):
        c.enable(True)
    near = np.array([0.3, math.radians(1.0), 0.0, 0.0])
    settled = []
    for k in range(700):
        x = near if k != 200 else np.array([0.3, math.radians(3.0), 0.0, 0.0])  # one wobble
        want = core.update(x, dt)
        assert fast.update(x, dt) == pytest.approx(want, rel=1e-9, abs=1e-9)
        settled.append(core.settled)
    # 2 deg for 0.5 s counted from the wobble on (sample 201): settled from sample 701 on
    assert not any(settled) and core.mode == Mode.BALANCE
    for _ in range(100):  # the settled gains, the float form alike
        want = core.update(near, dt)
        assert fast.update(near, dt) == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert core.settled and fast.settled
    # the switch restarted the reference at the arm, ramping at settled_return_rate
    rate = core.params.settled_return_rate
    assert rate > 0 and core.arm_reference == pytest.approx(0.3 - 100 * rate * dt, abs=1e-9)
    core.update(np.array([0.0, math.radians(40.0), 0.0, 0.0]), dt)  # fell
    core.update(np.array([0.0, math.radians(5.0), 0.0, 0.0]), dt)  # caught again
    assert core.mode == Mode.BALANCE and not core.settled


@pytest.mark.slow
def test_the_settled_gains_are_blended_in_over_settled_blend_s(cfg_1khz):
    cfg = cfg_1khz.with_values(controller__settled_q_weights=[200.0, 50.0, 30.0, 1.0],
                               controller__settled_after_s=0.1, controller__settled_blend_s=0.2,
                               controller__observer=False)
    core = cfg.controller_core()
    catch, settled = core.balance, core.settled_balance
    core.enable(True)
    near, dt = np.array([0.0, math.radians(1.0), 0.0, 0.0]), cfg.dt
    laws, blended = [], core._blended

    def spy(dt):  # the law each settled sample's command used
        laws.append(blended(dt))
        return laws[-1]
    core._blended = spy
    for _ in range(400):
        core.update(near, dt)
    # the switch after 0.1 s; half-way through the 0.2 s blend, the mean of the two designs
    middle = laws[99]
    assert middle.k_state == pytest.approx(0.5 * (catch.k_state + settled.k_state), rel=2e-2)
    assert middle.k_delay == pytest.approx(0.5 * (catch.k_delay + settled.k_delay), rel=2e-2)
    first = catch.k_state + (settled.k_state - catch.k_state) * dt / 0.2  # one sample in
    assert laws[0].k_state == pytest.approx(first, rel=1e-9)
    assert laws[-1] is settled  # the blend over: the settled design itself


@pytest.mark.slow
def test_swing_up_law_from_paper_eq22_also_swings_up():
    cfg = RigConfig.from_file(CONFIG, {'swing_up.law': 'energy_volts'})
    a = run_configured(cfg, 8.0)
    errors = np.abs(wrap_deg(a['x'][:, 1]))
    assert 'balance' in set(a['mode']) and errors[-500:].max() < 2.0


@pytest.mark.unit
def test_pfl_torque_produces_the_requested_arm_acceleration(cfg_1khz):
    plant = cfg_1khz.plant()
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-3, 3, 4)
        torque = arm_torque_for_acceleration(plant, x, 7.5)
        assert plant.accelerations(x[:2], x[2:], torque)[0] == pytest.approx(7.5, rel=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize('change, reason', [
    ({'controller.r_weight': -1.0}, 'r_weight'),
    ({'controller.q_weights': [1.0, -2.0, 0.0, 0.0]}, 'q_weights'),
    ({'controller.q_weights': [1.0, 1.0]}, 'q_weights'),
])
def test_lqr_design_rejects_bad_weights(cfg_1khz, change, reason):
    rig = cfg_1khz.rig()
    q = change.get('controller.q_weights', cfg_1khz.q_weights())
    r = change.get('controller.r_weight', 1.0)
    with pytest.raises(LqrDesignError, match=reason):
        design_lqr(rig, np.zeros(2), q, r, 1e-3)


@pytest.mark.unit
def test_lqr_design_rejects_an_uncontrollable_plant(cfg_1khz):
    rig = cfg_1khz.with_values(plant__l1=1e-3, plant__m2=1e-4).rig()
    rig.plant.c2 = 0.0  # no coupling: the pendulum cannot be moved by the arm
    with pytest.raises(LqrDesignError, match='not controllable'):
        design_lqr(rig, np.zeros(2), [1, 1, 1, 1], 1.0, 1e-3)


@pytest.mark.unit
def test_supervisor_faults_beyond_the_arm_hard_limit_and_on_nan(cfg_1khz):
    ctl = cfg_1khz.controller_core()
    ctl.enable(True)
    limit = ctl.params.arm_hard_limit
    assert ctl.update(np.array([limit + 0.1, math.pi, 0, 0]), 1e-3) == 0.0
    assert ctl.mode == Mode.FAULT and 'hard limit' in ctl.fault_reason
    assert ctl.update(np.array([0.0, 0.1, 0, 0]), 1e-3) == 0.0  # latched
    ctl.enable(True)
    assert ctl.mode == Mode.SWING_UP
    assert ctl.update(np.array([0.0, math.nan, 0, 0]), 1e-3) == 0.0
    assert ctl.mode == Mode.FAULT


@pytest.mark.unit
def test_supervisor_switching_thresholds(cfg_1khz):
    ctl = cfg_1khz.controller_core()
    ctl.enable(True)
    ctl.update(np.array([0.0, math.radians(22.0), 0.0, 0.5]), 1e-3)
    assert ctl.mode == Mode.SWING_UP  # inside 25 deg: coasting, not yet balancing
    assert ctl.update(np.array([0.0, math.radians(22.0), 0.0, 0.5]), 1e-3) == 0.0
    ctl.update(np.array([0.0, math.radians(19.0) + 2 * math.pi, 0.0, 0.5]), 1e-3)
    assert ctl.mode == Mode.BALANCE  # continuous angle: wrapped before comparing
    target = ctl.swing_up.energy_offset
    ctl.update(np.array([0.0, math.radians(31.0), 0.0, 0.0]), 1e-3)
    assert ctl.mode == Mode.SWING_UP  # fell: back to swing-up
    assert ctl.swing_up.energy_offset == pytest.approx(target - 0.01)  # and told the law
    ctl.enable(False)
    assert ctl.update(np.array([0.0, 0.0, 0, 0]), 1e-3) == 0.0 and ctl.mode == Mode.IDLE


@pytest.mark.unit
def test_quantise_is_whole_counts_from_the_reference():
    step = 2 * math.pi / 2048
    got = quantise(np.array([0.0, 1.234, math.pi + 0.6 * step]), 2048, math.pi)
    counts = (got - math.pi) / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert got[2] == pytest.approx(math.pi + step)


@pytest.mark.unit
def test_velocity_estimator_tracks_a_ramp_with_the_filter_lag():
    est = VelocityEstimator(1, cutoff_hz=50.0)
    est.reset(np.zeros(1), 0.0)
    for k in range(1, 1000):
        v = est.update(np.array([2.0 * k * 1e-3]), k * 1e-3)
    assert v[0] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.unit
def test_simulator_refuses_nan_and_inf_and_counts_them(cfg_1khz):
    sim = PlantSimulator(cfg_1khz.rig(), cfg_1khz.sensing(), 1e-3, cfg_1khz.initial_state())
    assert sim.accept(math.nan) == 0.0 and sim.accept(math.inf) == 0.0
    assert sim.accept(25.0) == 10.0 and sim.accept(-3.0) == -3.0
    assert sim.commands_rejected == 2 and sim.commands_clamped == 1
    for _ in range(100):
        sim.advance(sim.accept(math.nan))
    assert np.allclose(sim.x, cfg_1khz.initial_state())  # 0 V: hanging rest stays put


@pytest.mark.unit
def test_command_delay_is_one_sample(cfg_1khz):
    sim = PlantSimulator(cfg_1khz.rig(), cfg_1khz.sensing(), 1e-3, cfg_1khz.initial_state(),
                         delay_samples=1)
    sim.advance(5.0)
    assert sim.applied == 0.0
    sim.advance(0.0)
    assert sim.applied == 5.0


@pytest.mark.unit
def test_energy_target_adapts_up_after_a_short_swing_and_down_after_a_pass_over_the_top(
        cfg_1khz):
    from rotpend_ros.core.control.swing_up import PflEnergySwingUp
    law = PflEnergySwingUp(cfg_1khz.rig(), 1, 200.0, 30.0, 0.02, 4.0, 2.0,
                           adapt_step=0.01, adapt_max=0.03, miss_angle=math.radians(20.0))

    def turn_at(deg):
        law.observe(np.array([0.0, math.radians(deg), 0.0, 0.5]))
        law.observe(np.array([0.0, math.radians(deg), 0.0, -0.5]))

    def pass_over_the_top():
        law.observe(np.array([0.0, math.radians(3.0), 0.0, -2.0]))
        law.observe(np.array([0.0, math.radians(-3.0), 0.0, -2.0]))

    turn_at(120.0)  # lower half: still pumping, no verdict
    turn_at(10.0)   # reached the catch region
    assert law.energy_offset == pytest.approx(0.02)
    turn_at(-23.0)  # inside the coast zone but short of the catch: observed there too
    assert law.energy_offset == pytest.approx(0.03)
    for _ in range(5):
        turn_at(-40.0)  # short of the top, upper half
    assert law.energy_offset == pytest.approx(0.05)  # capped at +adapt_max
    law.reset()  # a new attempt after a fall keeps what was learnt
    assert law.energy_offset == pytest.approx(0.05)
    for _ in range(8):
        pass_over_the_top()
        law.reset()
    assert law.energy_offset == pytest.approx(-0.01)  # floored at -adapt_max
    law.forget()
    law.fell()  # a lost catch: the approach was too fast
    assert law.energy_offset == pytest.approx(0.01)
    law.forget()  # enable starts from the configured target again
    assert law.energy_offset == pytest.approx(0.02)


def swing_through(adapter, degrees, rng, noise_deg=0.5, rate_noise=3.0):
    """Feed ``adapter`` a pendulum moving through ``degrees`` (from upright), with the angle
    noise of a noisy encoder and the rate noise of its differenced velocity."""
    for deg in degrees:
        error = math.radians(deg + rng.normal(0.0, noise_deg))
        adapter.observe(error, rng.normal(0.0, rate_noise))


@pytest.mark.unit
def test_on_a_noisy_encoder_the_angle_finds_each_turning_point_once():
    from rotpend_ros.core.control.swing_up import EnergyTargetAdapter
    rng = np.random.default_rng(5)
    # Rising from hanging to 40 deg short of the top, lingering there, falling back.
    swing = np.concatenate([np.linspace(180.0, 40.0, 200), np.full(60, 40.0),
                            np.linspace(40.0, 180.0, 200)])
    by_rate = EnergyTargetAdapter(0.0, 0.01, 1.0, math.radians(20.0))
    swing_through(by_rate, swing, rng)
    assert by_rate.value > 0.1  # the rate's noise faked ten turning points and more
    by_angle = EnergyTargetAdapter(0.0, 0.01, 1.0, math.radians(20.0),
                                   hysteresis=math.radians(2.0))
    swing_through(by_angle, swing, rng)
    assert by_angle.value == pytest.approx(0.01)  # one short swing, one step up
    swing_through(by_angle, -swing, rng)  # the same on the other side
    assert by_angle.value == pytest.approx(0.02)


@pytest.mark.unit
def test_the_angle_counts_a_pass_over_the_top_but_not_a_hover_near_it():
    from rotpend_ros.core.control.swing_up import EnergyTargetAdapter
    rng = np.random.default_rng(6)
    adapter = EnergyTargetAdapter(0.0, 0.01, 1.0, math.radians(20.0),
                                  hysteresis=math.radians(2.0))
    swing_through(adapter, np.linspace(170.0, 10.0, 100), rng)
    swing_through(adapter, np.full(200, 0.0), rng)  # coasting about upright in the noise
    assert adapter.value == pytest.approx(0.0)
    swing_through(adapter, np.linspace(-1.0, -60.0, 50), rng)  # and over it
    assert adapter.value == pytest.approx(-0.01)


@pytest.mark.unit
def test_a_fall_is_no_short_swing_and_lowers_the_target_by_its_factor():
    from rotpend_ros.core.control.swing_up import EnergyTargetAdapter
    rng = np.random.default_rng(7)
    adapter = EnergyTargetAdapter(0.0, 0.01, 1.0, math.radians(20.0),
                                  hysteresis=math.radians(2.0), fall_factor=2.0)
    adapter.fell()
    adapter.reset()  # swing-up again, the pendulum falling away from the top
    assert adapter.value == pytest.approx(-0.02)
    swing_through(adapter, np.linspace(30.0, 170.0, 100), rng)
    assert adapter.value == pytest.approx(-0.02)


@pytest.mark.unit
def test_the_parallel_swing_up_adapts_pendulum_1s_energy_target():
    """The same turning-point verdicts as the Furuta law, on the first energy term only."""
    from rotpend_ros.core.control.double_parallel_swing_up import ParallelSwingParams, \
        make_parallel_swing_up
    from rotpend_ros.core.compiled.control import FastEnergyShapingSwingUp
    rig = RigConfig.from_file('config/double_parallel_strong.yaml').rig()
    law = make_parallel_swing_up(rig, ParallelSwingParams(energy_offset=0.01, adapt_step=0.01,
                                                          adapt_max=0.02))
    damping = law.targets()[1]
    law.observe(np.array([0.0, math.radians(-120.0), math.pi, 0.0, 0.5, 0.0]))  # lower half
    law.observe(np.array([0.0, math.radians(-40.0), math.pi, 0.0, 0.5, 0.0]))
    law.observe(np.array([0.0, math.radians(-40.0), math.pi, 0.0, -0.5, 0.0]))
    assert law.targets() == pytest.approx([0.02, damping])  # short of the top: up
    fast = FastEnergyShapingSwingUp.from_law(law)
    assert fast.adapter is not law.adapter and fast.targets() == law.targets()
    x = np.array([0.1, 2.0, 3.0, 0.2, 1.5, -0.4])
    assert fast.shaping_signal(x) == pytest.approx(law.shaping_signal(x), rel=1e-12)
    for _ in range(4):
        law.fell()  # a lost catch: the approach was too fast
    assert law.targets()[0] == pytest.approx(-0.01)  # floored at -adapt_max
    law.forget()
    assert law.targets()[0] == pytest.approx(0.01)
    assert fast.targets()[0] == pytest.approx(0.02)  # the fast copy learnt on its own


@pytest.mark.unit
@pytest.mark.parametrize('observer', [False, True])
def test_a_gain_change_in_balance_keeps_the_controller_state(observer):
    """retune: the command after a gain change is what the new gains give from the running
    state (previous command of the delay compensation, arm reference, observer estimate)."""
    cfg = RigConfig.from_file(CONFIG, {'controller.observer': observer})
    rig = cfg.rig()
    ctrl = cfg.controller_core(rig)
    ctrl.enable(True)
    sim = cfg.plant_simulator(np.array([0.1, math.radians(5.0), 0.0, 0.0]), rig)
    for _ in range(300):  # 0.6 s of balance
        s = sim.sample()
        sim.advance(sim.accept(ctrl.update(np.concatenate([s.position, s.velocity]), cfg.dt)))
    assert ctrl.mode == Mode.BALANCE and abs(ctrl.previous_lqr) > 1e-3
    changes = ctrl.mode_changes
    retuned = cfg.with_values(controller__r_weight=1.0).controller_core(rig)
    assert not np.allclose(retuned.balance.k_state, ctrl.balance.k_state)
    # What the new gains imply: this very controller with only its design swapped.
    expected = copy.deepcopy(ctrl)
    expected.balance = retuned.balance
    fresh = copy.deepcopy(expected)
    fresh.previous_lqr = 0.0
    s = sim.sample()
    x = np.concatenate([s.position, s.velocity])
    ctrl.retune(retuned)
    got = ctrl.update(x, cfg.dt)
    assert got == pytest.approx(expected.update(x, cfg.dt), abs=1e-12)
    assert ctrl.mode == Mode.BALANCE and ctrl.mode_changes == changes
    # The state that the old hand copy lost: a zeroed previous command gives another command.
    assert abs(fresh.update(x, cfg.dt) - got) > 1e-3


@pytest.mark.unit
@pytest.mark.parametrize('scale', [0.01, 1.0, 30.0, 300.0])
def test_the_one_zoh_agrees_with_python_control_c2d(scale):
    import control
    from rotpend_ros.core.control.lqr import delay_augmented, discretise
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(6, 6)) * scale, rng.normal(size=(6, 1))
    ref = control.c2d(control.ss(a, b, np.eye(6), np.zeros((6, 1))), 0.01, 'zoh')
    a_d, b_d = discretise(a, b[:, 0], 0.01)
    np.testing.assert_allclose(a_d, ref.A, rtol=1e-12, atol=1e-12 * np.abs(ref.A).max())
    np.testing.assert_allclose(b_d, ref.B, rtol=1e-12, atol=1e-12 * np.abs(ref.B).max())
    a_aug, b_aug = delay_augmented(a_d, b_d)
    x, u_prev, u = rng.normal(size=6), 0.3, -0.7
    np.testing.assert_allclose(a_aug @ np.append(x, u_prev) + b_aug[:, 0] * u,
                               np.append(a_d @ x + b_d[:, 0] * u_prev, u))


@pytest.mark.unit
def test_riccati_gains_are_python_controls_to_the_last_bits():
    """lqr.dare_gain / dlqe_gain solve what python-control's dlqr / dlqe solve (scipy method),
    on random discrete systems of the rigs' sizes."""
    import control
    from rotpend_ros.core.control.lqr import dare_gain, dlqe_gain, is_controllable
    rng = np.random.default_rng(3)
    for n in (4, 5, 6, 7):
        a = np.eye(n) + 0.05 * rng.standard_normal((n, n))
        b = rng.standard_normal((n, 1))
        q = np.diag(rng.uniform(0.1, 50.0, n))
        r = np.array([[rng.uniform(0.5, 5.0)]])
        k_ref, _, eig_ref = control.dlqr(a, b, q, r)
        _, k, eig = dare_gain(a, b, q, r, np.zeros((n, 1)))
        np.testing.assert_allclose(k, k_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(eig_ref), atol=1e-12)
        assert is_controllable(a, b) == (np.linalg.matrix_rank(control.ctrb(a, b)) == n)
        c = np.hstack([np.eye(2), np.zeros((2, n - 2))])
        g = np.hstack([b, np.eye(n)])
        qn = np.diag([0.25] + [1e-6] * n)
        rn = np.eye(2) * 1e-6
        l_ref, _, _ = control.dlqe(a, g, c, qn, rn)
        np.testing.assert_allclose(dlqe_gain(a, g, c, qn, rn), l_ref, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match='symmetric'):
        dare_gain(np.eye(2), np.ones((2, 1)), np.array([[1.0, 0.5], [0.0, 1.0]]), np.eye(1))
