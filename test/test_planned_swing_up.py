"""The Furuta rig's planned swing-up (swing_up.law: planned): the plan, its tracking, the
fallback to the energy law, the supervisor's handover and the float form of the law."""
import dataclasses
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant_checks import assert_fast_law_commands_as_the_reference
from rotpend_ros.core.score.cases import make_cases
from rotpend_ros.core.score.presets import read_presets
from rotpend_ros.core.score.runner import run_case
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control import planned_swing_up
from rotpend_ros.core.control.planned_swing_up import (PLAN_VERSION, PlannedSwingUp,
                                                       plan_furuta_swing_up, volts_dynamics)
from rotpend_ros.core.control.planning import cache_file, rig_key
from rotpend_ros.core.control.swing_up import EnergySwingParams, PflEnergySwingUp
from rotpend_ros.core.studies.closed_loop import run_closed_loop
from rotpend_ros.ros.paths import config_file

pytestmark = pytest.mark.slow

HANGING = np.array([0.0, math.pi, 0.0, 0.0])


@pytest.fixture(scope='module')
def cfg():
    return RigConfig.from_file(config_file('furuta.yaml'), {'swing_up.law': 'planned'})


@pytest.fixture(scope='module', autouse=True)
def plan_cache(tmp_path_factory, cfg):
    """Plans are cached in memory and on disk: keep this module's in a fresh directory. The
    shipped rig's plan, which ``make build`` solved and cached (the solver's own test), is
    copied in when the build left it: these tests check that plan, they need not solve it
    again (a minute and a half of the suite's CPU); without it they solve it."""
    p = cfg.section(EnergySwingParams, 'swing_up')
    key = (PLAN_VERSION, rig_key(cfg.rig()), p.plan_duration, p.plan_intervals,
           p.plan_voltage)
    built = cache_file('furuta_swing_up', key)
    fresh = tmp_path_factory.mktemp('plans')
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planned_swing_up, '_PLANS', {})
        mp.setattr(planned_swing_up, '_TRACKING', {})
        mp.setenv('ROTPEND_CACHE_DIR', str(fresh))
        if built.exists():
            shutil.copy(built, cache_file('furuta_swing_up', key))
        yield


@pytest.fixture(scope='module')
def rig(cfg):
    return cfg.rig()


@pytest.fixture(scope='module')
def params(cfg):
    return cfg.section(EnergySwingParams, 'swing_up')


def test_the_plan_meets_its_boundaries_its_voltage_and_the_model(rig, params):
    plan = plan_furuta_swing_up(rig, params)
    np.testing.assert_allclose(plan.x[0], HANGING, atol=1e-9)
    np.testing.assert_allclose(plan.x[-1], np.zeros(4), atol=1e-9)
    assert plan.defect < 1e-6 and plan.duration == pytest.approx(params.plan_duration)
    assert np.max(np.abs(plan.u)) <= params.plan_voltage + 1e-9
    # Independent check: an adaptive integration of the model under the planned (linearly
    # interpolated) voltage follows the plan over its first 80 % (the upright end is
    # unstable open loop); 5 deg would flag a plan that does not follow the model.
    dynamics = volts_dynamics(rig)
    until = 0.8 * plan.duration
    sol = solve_ivp(lambda t, x: dynamics(x, float(np.interp(t, plan.t, plan.u))),
                    (0.0, until), plan.x[0], rtol=1e-9, atol=1e-9, max_step=1e-3)
    expected = [np.interp(until, plan.t, plan.x[:, j]) for j in range(2)]
    assert np.max(np.abs(sol.y[:2, -1] - expected)) < math.radians(5.0)


def test_the_plan_is_read_back_from_disk(rig, params):
    first = plan_furuta_swing_up(rig, params)
    cached = list(Path(os.environ['ROTPEND_CACHE_DIR']).glob('furuta_swing_up_*.npz'))
    assert len(cached) == 1
    planned_swing_up._PLANS.clear()
    again = plan_furuta_swing_up(rig, params)
    assert again is not first
    np.testing.assert_array_equal(again.u, first.u)


def test_from_hanging_rest_within_2_deg_by_1_5_s_with_the_arm_at_rest(cfg):
    """The nominal target of doc/controllers.md, in the core simulation (score's `planned`
    controller)."""
    presets = read_presets(config_file('controllers'))
    case = make_cases(cfg.values, {'planned': presets['planned']}, [], 0, 0, 7.0, 7.0)[0]
    outcome = run_case(case)
    p = outcome.performance
    assert p.success and p.settle_s <= 1.5, p
    assert p.arm_excursion_deg < 100.0  # the energy law's swing-up turns the arm by 225 deg
    modes = outcome.trace['mode']
    assert list(dict.fromkeys(modes)) == ['swing_up', 'balance']  # caught once, held


def test_it_tracks_only_from_hanging_rest(rig, params):
    fallback = PflEnergySwingUp(rig, 1, params.accel_gain, params.accel_limit,
                                params.energy_offset, params.arm_kp, params.arm_kd)
    law = PlannedSwingUp(rig, params, fallback)
    law.prepare(0.002)
    swinging = np.array([0.3, 2.0, 1.0, 3.0])
    assert law.command(swinging) == pytest.approx(fallback.command(swinging))
    assert law.phase == 'fallback' and law.attempts == 0
    assert law.may_coast() and law.catch_deg(20.0) == 20.0
    law.reset()
    volts = law.command(HANGING + [0.2, 0, 0, 0])  # the arm anywhere: the plan starts there
    assert law.phase == 'track' and law.attempts == 1 and law.arm_offset == pytest.approx(0.2)
    assert abs(volts) > 5.0  # the plan starts at full push
    assert not law.may_coast() and law.catch_deg(20.0) == params.handover_deg


def test_a_tracking_error_beyond_abort_deg_hands_over_to_the_energy_law(rig, params):
    fallback = PflEnergySwingUp(rig, 1, params.accel_gain, params.accel_limit,
                                params.energy_offset, params.arm_kp, params.arm_kd)
    law = PlannedSwingUp(rig, params, fallback)
    law.prepare(0.002)
    law.command(HANGING)
    off = law.x_ref[1] + [0.0, math.radians(params.abort_deg + 1.0), 0.0, 0.0]
    assert law.command(off) == pytest.approx(fallback.command(off))
    assert law.phase == 'fallback'


def test_only_the_fallbacks_own_swings_adapt_its_energy_target(rig, params):
    fallback = PflEnergySwingUp(rig, 1, params.accel_gain, params.accel_limit,
                                params.energy_offset, params.arm_kp, params.arm_kd,
                                adapt_step=0.01, adapt_max=0.1)
    law = PlannedSwingUp(rig, params, fallback)
    law.prepare(0.002)
    law.command(HANGING)
    for rate in (0.5, -0.5, 0.5, -0.5):  # turning points 40 deg short of the top
        law.observe(np.array([0.0, math.radians(40.0), 0.0, rate]))
    assert fallback.energy_offset == pytest.approx(params.energy_offset)
    law.phase = 'fallback'
    for rate in (0.5, -0.5):
        law.observe(np.array([0.0, math.radians(40.0), 0.0, rate]))
    assert fallback.energy_offset == pytest.approx(params.energy_offset + 0.01)


def test_while_tracking_the_supervisor_neither_coasts_nor_catches_wide(cfg, rig, params):
    controller = cfg.controller_core(rig)
    controller.enable(True)
    controller.update(HANGING, cfg.dt)
    law = controller.swing_up
    assert law.phase == 'track'
    law.step = int(round(1.1 / cfg.dt))  # late in the plan
    near = law.x_ref[law.step].copy()
    near[1] = math.radians(15.0)  # inside swing_off_deg and catch_deg, outside handover_deg
    volts = controller.update(near, cfg.dt)
    assert controller.mode.value == 'swing_up' and volts != 0.0
    inside = law.x_ref[law.step].copy()
    inside[1] = math.radians(params.handover_deg / 2)
    controller.update(inside, cfg.dt)
    assert controller.mode.value == 'balance'


def test_the_fast_planned_law_commands_what_the_reference_does(cfg, rig):
    """From hanging rest: plan, track, hand over; the float controller (core/compiled) gives the
    reference's commands, modes and phases sample by sample."""
    from rotpend_ros.core.compiled.control import FastPflEnergySwingUp, FastSwitchingController
    reference = cfg.controller_core(rig)
    reference.enable(True)
    run = run_closed_loop(cfg.plant_simulator(), reference, 2.5).arrays()
    assert {'swing_up', 'balance'} <= set(run['mode'])
    ref = cfg.controller_core(rig)
    fast = FastSwitchingController.from_controller(cfg.controller_core(rig))
    assert isinstance(fast.swing_up, PlannedSwingUp)
    assert isinstance(fast.swing_up.fallback, FastPflEnergySwingUp)
    assert_fast_law_commands_as_the_reference(ref, fast, run['measured'], cfg.dt)


def test_a_rig_without_a_plan_swings_up_with_the_fallback_and_says_why(rig, params, cfg):
    # 0.5 V for 0.3 s cannot lift the pendulum: the planner finds no trajectory, and the law
    # (as on an identified rig the planner cannot solve for) swings up with its fallback.
    hopeless = dataclasses.replace(params, plan_voltage=0.5, plan_duration=0.3,
                                   plan_intervals=20)

    def energy():
        return PflEnergySwingUp(rig, 1, params.accel_gain, params.accel_limit,
                                params.energy_offset, params.arm_kp, params.arm_kd)
    law = PlannedSwingUp(rig, hopeless, energy())
    law.prepare(cfg.dt)
    law.warm_up()
    assert 'swing-up planning failed' in law.plan_error
    reference = energy()
    reference.prepare(cfg.dt)
    x = HANGING + np.array([0.0, 0.01, 0.0, 0.0])
    assert law.command(x) == pytest.approx(reference.command(x))
    assert law.phase == 'fallback'
