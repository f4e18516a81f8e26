"""Serial double pendulum (paper 002): model against the paper's rows, linearisation, energy,
K_u2, balance and swing-up in the core simulation."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from plant_checks import (assert_fast_law_commands_as_the_reference, assert_linearisation_matches,
                          assert_mass_matrix_spd, energy_drift)
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.lqr import is_controllable
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.studies.closed_loop import run_configured

SERIAL = Path(__file__).resolve().parent.parent / 'config' / 'double_serial.yaml'


@pytest.fixture(scope='module', autouse=True)
def plan_cache(tmp_path_factory):
    """Plans are cached on disk: keep this module's in a fresh directory of its own."""
    from rotpend_ros.core.control.double_serial_swing_up import plan_swing_up, tracking_lqr
    plan_swing_up.cache_clear()
    tracking_lqr.cache_clear()
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv('ROTPEND_CACHE_DIR', str(tmp_path_factory.mktemp('plans')))
        yield
    plan_swing_up.cache_clear()
    tracking_lqr.cache_clear()


@pytest.fixture(scope='module')
def cfg():
    return RigConfig.from_file(SERIAL)


@pytest.fixture(scope='module')
def rig(cfg):
    return cfg.rig()


def paper_rows(p, q, qd):
    """Rows 2-3 of paper 002 eq 1 as printed: M, C qd + G (with its friction terms)."""
    k1 = (p.m1 * p.l1 + p.m2 * p.link1 + p.mb * p.link1) * p.l0
    k2 = p.j1 + p.m1 * p.l1 ** 2 + p.m2 * p.link1 ** 2 + p.mb * p.link1 ** 2
    k3, k4, k5 = p.m2 * p.l2 * p.l0, p.m2 * p.l2 * p.link1, p.j2 + p.m2 * p.l2 ** 2
    t1, t2 = q[1], q[2]
    d0, d1, d2 = qd
    m = np.array([[k1 * math.cos(t1), k2, k4 * math.cos(t1 - t2)],
                  [k3 * math.cos(t2), k4 * math.cos(t1 - t2), k5]])
    c21 = (-0.5 * (p.j1 + p.m1 * p.l1 ** 2 + p.m2 * p.link1 ** 2) * d0 * math.sin(2 * t1)
           - k4 * d0 * math.cos(t1) * math.sin(t2) - 0.5 * p.mb * p.link1 ** 2 * d0
           * math.sin(2 * t1))
    c = np.array([[c21, p.c1 + p.c2, k4 * d2 * math.sin(t1 - t2) - p.c2],
                  [-0.5 * k5 * d0 * math.sin(2 * t2) - k4 * d0 * math.sin(t1) * math.cos(t2),
                   -k4 * d1 * math.sin(t1 - t2) - p.c2, p.c2]])
    g = np.array([-(p.m1 * p.g * p.l1 + p.m2 * p.g * p.link1) * math.sin(t1)
                  - p.mb * p.g * p.link1 * math.sin(t1), -p.m2 * p.g * p.l2 * math.sin(t2)])
    return m, c @ qd + g


@pytest.mark.unit
def test_rod_rows_match_paper(rig):
    plant = rig.plant
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, qd = rng.uniform(-4, 4, 3), rng.uniform(-5, 5, 3)
        m_paper, h_paper = paper_rows(plant.params, q, qd)
        np.testing.assert_allclose(plant.mass_matrix(q)[1:], m_paper, rtol=1e-12, atol=1e-15)
        h = plant.velocity_forces(q, qd) + plant.gravity_forces(q) + plant.friction.torques(qd)
        np.testing.assert_allclose(h[1:], h_paper, rtol=1e-10, atol=1e-12)


@pytest.mark.unit
def test_arm_row_is_errata_m00(rig):
    p, plant = rig.plant.params, rig.plant
    q = np.array([0.2, 0.7, -1.1])
    s1, s2 = math.sin(q[1]), math.sin(q[2])
    m00 = (p.j0 + p.l0 ** 2 * (p.m1 + p.m2 + p.mb)
           + (p.j1 + p.m1 * p.l1 ** 2 + (p.m2 + p.mb) * p.link1 ** 2) * s1 ** 2
           + (p.j2 + p.m2 * p.l2 ** 2) * s2 ** 2 + 2 * p.m2 * p.link1 * p.l2 * s1 * s2)
    assert plant.mass_matrix(q)[0, 0] == pytest.approx(m00, rel=1e-12)


@pytest.mark.unit
def test_control_strength_is_outer_rod_response_to_arm_acceleration(rig):
    plant = rig.plant
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, qd = rng.uniform(-4, 4, 3), rng.uniform(-3, 3, 3)
        slope = (plant.rod_accelerations(q, qd, 1.0)[1]
                 - plant.rod_accelerations(q, qd, -1.0)[1]) / 2.0
        k_u2, k = plant.control_strength(q[1], q[2])
        assert slope == pytest.approx(float(k * k_u2), rel=1e-9)


@pytest.mark.unit
def test_upright_linearisation_controllable_and_unstable(rig):
    a, b = rig.linearise(np.zeros(3))
    assert is_controllable(a, b)
    assert np.sum(np.linalg.eigvals(a).real > 0.5) == 2  # two unstable modes upright


@pytest.mark.unit
@pytest.mark.parametrize('q_eq', [[0, 0, 0], [0.5, 0, math.pi], [0, math.pi, math.pi]])
def test_linearisation_matches_finite_differences(rig, q_eq):
    assert_linearisation_matches(rig, np.array(q_eq, dtype=float))


@pytest.mark.unit
def test_energy_conserved_without_friction(rig):
    x0 = np.array([0.0, 2.5, -1.0, 2.0, 3.0, -4.0])
    assert energy_drift(rig, x0, 3.0, dt=5e-4) < 1e-6


@pytest.mark.unit
def test_mass_matrix_symmetric_positive_definite(rig):
    assert_mass_matrix_spd(rig)


@pytest.mark.slow
def test_balance_from_tilt_holds_within_one_degree(cfg):
    x0 = np.array([0.0, math.radians(3.0), math.radians(3.0), 0.0, 0.0, 0.0])
    trace = run_configured(cfg, 11.5, x0)
    summary = summarise(trace['t'], trace['x'][:, :3], trace['mode'], cfg.target(),
                        tolerance_deg=1.0, hold_s=10.0)
    assert summary.balanced, summary
    assert set(trace['mode']) == {'balance'}


@pytest.mark.slow
def test_planned_swing_up_meets_model_and_boundaries(cfg, rig):
    from rotpend_ros.core.control.double_serial_swing_up import SerialSwingParams, plan_swing_up
    p = cfg.section(SerialSwingParams, 'swing_up')
    plan = plan_swing_up(rig.plant.params, p.duration, p.intervals)
    np.testing.assert_allclose(plan.x[0], [0, math.pi, math.pi, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(plan.x[-1], np.zeros(6), atol=1e-9)
    assert plan.defect < 1e-6
    # Independent check: RK4 of the acceleration model under the planned input stays close
    # to the plan for the first half (the upright end is unstable open loop).  Trapezoidal
    # collocation on 40 intervals is coarse: about 6 deg off at mid-swing (the tracking LQR
    # absorbs it); 10 deg would flag a plan that does not follow the model.
    from rotpend_ros.core.model.integrate import integrate
    x, dt = plan.x[0].copy(), 1e-3
    half = plan.duration / 2
    for k in range(int(round(half / dt))):
        u = float(np.interp((k + 0.5) * dt, plan.t, plan.u))
        x = integrate(lambda s: rig.plant.acceleration_input_derivative(s, u), x, dt)
    expected = np.array([np.interp(half, plan.t, plan.x[:, j]) for j in range(3)])
    assert np.max(np.abs(x[:3] - expected)) < math.radians(10.0)


@pytest.mark.slow
def test_swing_up_settles_first_when_not_at_rest(cfg, rig):
    from rotpend_ros.core.control.double_serial_swing_up import (SerialSwingParams,
                                                                 TrajectorySwingUp)
    law = TrajectorySwingUp(rig, cfg.section(SerialSwingParams, 'swing_up'))
    law.prepare(cfg.dt)
    swinging = np.array([0.0, 2.5, 3.6, 0.0, 1.0, -2.0])
    law.command(swinging)
    assert law.phase == 'settle' and law.attempts == 0
    law.command(cfg.initial_state())
    assert law.phase == 'track' and law.attempts == 1


@pytest.mark.slow
def test_swing_up_from_hanging_rest_to_balance(cfg):
    trace = run_configured(cfg, 4.0, cfg.initial_state())
    modes = trace['mode']
    assert modes[0] == 'swing_up' and 'balance' in modes
    caught = int(np.flatnonzero(modes == 'balance')[0])
    assert np.all(modes[caught:] == 'balance')
    last = trace['t'] >= trace['t'][-1] - 0.5
    errors = np.degrees(np.abs(trace['x'][last, 1:3]))
    assert errors.max() < 2.0
    assert np.max(np.abs(trace['volts'])) <= cfg.rig().voltage_limit


@pytest.mark.slow
def test_plan_is_reloaded_from_disk(cfg, rig):
    from rotpend_ros.core.control.double_serial_swing_up import (SerialSwingParams, cache_path,
                                                                 plan_swing_up)
    p = cfg.section(SerialSwingParams, 'swing_up')
    first = plan_swing_up(rig.plant.params, p.duration, p.intervals)
    assert cache_path(rig.plant.params, p.duration, p.intervals).exists()
    plan_swing_up.cache_clear()
    again = plan_swing_up(rig.plant.params, p.duration, p.intervals)
    np.testing.assert_array_equal(again.u, first.u)


@pytest.mark.slow
def test_tracking_gains_are_reloaded_from_disk_equal_to_a_fresh_design(cfg, rig):
    from rotpend_ros.core.control.double_serial_swing_up import (SerialSwingParams, TimeVaryingLqr,
                                                                 cache_path, plan_swing_up,
                                                                 tracking_lqr)
    p = cfg.section(SerialSwingParams, 'swing_up')
    args = (rig.plant.params, p.duration, p.intervals, cfg.dt, tuple(p.track_q_weights),
            p.track_r_weight)
    first = tracking_lqr(*args)
    assert cache_path(*args[:3], args[3:]).exists()
    tracking_lqr.cache_clear()
    again = tracking_lqr(*args)
    assert again is not first
    dynamics = rig.plant.acceleration_input_derivative
    x_ref, u_ref = plan_swing_up(*args[:3]).sample(dynamics, cfg.dt)
    fresh = TimeVaryingLqr(dynamics, x_ref, u_ref, cfg.dt, p.track_q_weights,
                           p.track_r_weight)
    assert again.gains.shape == (len(x_ref) - 1, 7)
    np.testing.assert_array_equal(again.gains, fresh.gains)
    np.testing.assert_array_equal(again.final_gain, fresh.final_gain)


@pytest.mark.unit
def test_the_fast_tracking_law_commands_what_the_reference_does(cfg, rig):
    """From hanging rest: plan, track, catch; the float law (core/compiled/control.py) gives the
    reference's commands and modes sample by sample."""
    from rotpend_ros.core.compiled.control import FastSwitchingController, FastTrajectorySwingUp
    from rotpend_ros.core.compiled.rig import FastRig
    from rotpend_ros.core.studies.closed_loop import run_closed_loop
    reference = cfg.controller_core(rig)
    reference.enable(True)
    run = run_closed_loop(cfg.plant_simulator(None, FastRig.from_rig(rig)), reference,
                          3.5).arrays()
    assert {'swing_up', 'balance'} <= set(run['mode'])
    ref = cfg.controller_core(rig)
    fast = FastSwitchingController.from_controller(cfg.controller_core(rig))
    assert isinstance(fast.swing_up, FastTrajectorySwingUp)
    assert_fast_law_commands_as_the_reference(ref, fast, run['measured'], cfg.dt)


@pytest.mark.unit
def test_supervisor_restarts_the_attempt_after_a_fall(cfg, rig):
    controller = cfg.controller_core(rig)
    controller.enable(True)
    upright = np.zeros(6)
    controller.update(upright, cfg.dt)
    assert controller.mode.value == 'balance'
    law = controller.swing_up
    law.phase, law.step = 'track', 500  # as if an attempt had been under way
    controller.update(np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]), cfg.dt)  # 57 deg: fallen
    assert controller.mode.value == 'swing_up'
    assert law.phase == 'settle'
