"""The multi-model (robust) LQR: gradient, stability on its samples, seeds, cache, and the
observer's prediction through host stalls."""
import math

import numpy as np
import pytest

from repo_paths import CONFIG as REPO_CONFIG
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control import robust_lqr
from rotpend_ros.core.control.lqr import LqrDesignError
from rotpend_ros.core.control.observer import BalanceObserver
from rotpend_ros.core.control.robust_lqr import (closed_loop_radii, design_rng,
                                                 design_robust_lqr, design_samples,
                                                 sample_rigs,
                                                 UncertaintySet)
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.score.cases import case_configs, case_seed
from rotpend_ros.core.score.conditions import CONDITIONS, Disturbance

pytestmark = pytest.mark.unit

CONFIG = REPO_CONFIG / 'furuta.yaml'
Q, R = np.array([5.0, 50.0, 30.0, 1.0]), 5.0
STEP = 2.0 * math.pi / 2048


@pytest.fixture(scope='module')
def cfg():
    return RigConfig.from_file(CONFIG, {'controller.design_uncertainty': 0.0})


@pytest.fixture(scope='module')
def design(cfg):
    return design_robust_lqr(cfg.rig(), np.zeros(2), Q, R, cfg.dt, UncertaintySet(
        0.3, 2, (STEP / math.sqrt(12.0),) * 2 + (0.0, 0.0), 16, 5))


def test_the_cost_gradient_is_the_finite_difference(cfg):
    rig = sample_rigs(cfg.rig(), 0.2, 1, design_rng(1))[0]
    a, b = rig.linearise(np.zeros(2))
    model = robust_lqr._model(*robust_lqr.discretise(a, b, cfg.dt), 2, np.diag(Q))
    nominal = robust_lqr.design_lqr(cfg.rig(), np.zeros(2), Q, R, cfg.dt, 1)
    k = np.concatenate([nominal.k_state, [nominal.k_delay]])
    noise = np.diag([1e-3, 2e-3, 0.1, 0.2]) ** 2
    cost, grad, radius = robust_lqr._cost(model, k, R, noise, 500.0, True)
    assert radius < 1.0 and math.isfinite(cost)
    for i in range(k.size):
        h = 1e-6 * max(abs(k[i]), 1.0)
        up, down = k.copy(), k.copy()
        up[i] += h
        down[i] -= h
        fd = (robust_lqr._cost(model, up, R, noise, 500.0, False)[0]
              - robust_lqr._cost(model, down, R, noise, 500.0, False)[0]) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-4, abs=1e-6 * abs(cost))


def test_every_sampled_closed_loop_is_stable_and_the_set_cost_falls(cfg, design):
    assert design.worst_radius < 1.0
    assert design.mean_cost_ratio < 1.0
    samples = design_samples(cfg.rig(), UncertaintySet(0.3, 2, None, 16, 5))
    assert {d for _, d in samples} == {1, 2, 3}
    rigs, delays = [r for r, _ in samples], [d for _, d in samples]
    radii = closed_loop_radii(design.design, rigs, np.zeros(2), delays)
    assert max(radii) < 1.0
    assert max(radii) == pytest.approx(design.worst_radius, abs=1e-9)
    assert np.all(np.abs(design.design.closed_loop) < 1.0)  # and the nominal loop


def test_the_design_is_deterministic_for_a_seed_and_moves_with_it(cfg, design):
    again = design_robust_lqr(cfg.rig(), np.zeros(2), Q, R, cfg.dt, UncertaintySet(
        0.3, 2, (STEP / math.sqrt(12.0),) * 2 + (0.0, 0.0), 16, 5))
    np.testing.assert_array_equal(again.design.k_state, design.design.k_state)
    assert again.design.k_delay == design.design.k_delay
    other = design_robust_lqr(cfg.rig(), np.zeros(2), Q, R, cfg.dt, UncertaintySet(
        0.3, 2, (STEP / math.sqrt(12.0),) * 2 + (0.0, 0.0), 16, 6))
    assert not np.array_equal(other.design.k_state, design.design.k_state)


def test_the_design_stream_and_the_score_draws_are_disjoint(cfg):
    """No score draw (any of the conditions, seeds 0-9, draws 0-99) starts from the state of
    a design stream (seeds 0-99): the spawn key keeps them apart."""
    design_states = {tuple(design_rng(s).bit_generator.state['state'].values())
                     for s in range(100)}
    design_first = {float(design_rng(s).uniform()) for s in range(100)}
    for seed in range(10):
        for cond in ('model_20', 'model_30'):
            for draw in range(100):
                rng = np.random.default_rng(case_seed(seed, CONDITIONS[cond].label, draw))
                assert tuple(rng.bit_generator.state['state'].values()) not in design_states
                assert float(rng.uniform()) not in design_first
    # and the model draws of score's case configs are not the design's
    values = dict(cfg.values)
    _, plant = case_configs(values, {}, Disturbance(model_spread=0.2),
                            case_seed(0, CONDITIONS['model_20'].label, 0))
    mine = sample_rigs(cfg.rig(), 0.2, 1, design_rng(0))[0]
    assert plant.values['plant.m1'] != mine.plant.params.m1


def test_a_set_the_nominal_gain_cannot_hold_is_refused_by_name(cfg):
    with pytest.raises(LqrDesignError, match='design_uncertainty'):
        design_robust_lqr(cfg.rig(), np.zeros(2), np.array([5.0, 50.0, 0.1, 0.5]), R, cfg.dt,
                          UncertaintySet(0.85, 6, None, 24, 0))
    with pytest.raises(LqrDesignError, match='design_models'):
        UncertaintySet(0.2, 0, None, 0, 0).check()


def test_the_config_designs_robustly_once_and_reads_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv('ROTPEND_CACHE_DIR', str(tmp_path))
    over = {'controller.design_uncertainty': 0.2, 'controller.design_delay_samples': 1,
            'controller.design_models': 8, 'controller.q_weights': list(Q)}
    first = RigConfig.from_file(CONFIG, over).design()
    assert 'robust LQR over 8 models' in first.note and list(tmp_path.glob('robust_lqr_*'))
    second = RigConfig.from_file(CONFIG, over).design()
    np.testing.assert_array_equal(first.k_state, second.k_state)
    nominal = RigConfig.from_file(CONFIG, {**over, 'controller.design_uncertainty': 0.0})
    assert nominal.design().note == ''
    assert not np.allclose(nominal.design().k_state, first.k_state)


def test_the_observer_predicts_through_missed_samples_from_the_command_held(cfg):
    """A stall of m samples: coast(m) then the next prediction equal m + 1 steps of the model
    with the command the plant held."""
    d = cfg.design()
    obs = BalanceObserver(d, STEP, 2.0, 1)
    x0 = np.array([0.01, 0.02, -0.1, 0.3])
    obs.reset(x0, 0.5)
    estimate = obs.correct(x0[:2])
    obs.predict(estimate, 1.5)            # 1.5 V sent this sample, in force from the next
    expected = d.a_d @ estimate + d.b_d[:, 0] * 0.5
    obs.coast(3)
    for _ in range(3):
        expected = d.a_d @ expected + d.b_d[:, 0] * 1.5
    np.testing.assert_allclose(obs.x_pred, expected, rtol=1e-12, atol=1e-15)


def test_missed_samples_reach_the_observer_only_in_balance(cfg):
    core = RigConfig.from_file(CONFIG, {'controller.observer': True}).controller_core()
    core.enable(True)
    before = core.observer.x_pred.copy()
    core.missed(5)  # swing-up: nothing to predict
    np.testing.assert_array_equal(core.observer.x_pred, before)
    core.mode = Mode.BALANCE
    core.observer.reset(np.array([0.0, 0.01, 0.0, 0.0]), 0.0)
    core.missed(5)
    assert not np.array_equal(core.observer.x_pred, np.array([0.0, 0.01, 0.0, 0.0]))


def test_missed_samples_move_a_tracked_plan_on():
    core = RigConfig.from_file(CONFIG, {'swing_up.law': 'planned'}).controller_core()
    core.enable(True)
    core.update(np.array([0.0, math.pi, 0.0, 0.0]), core.balance.dt)
    assert core.swing_up.phase == 'track' and core.swing_up.step == 1
    core.missed(7)
    assert core.swing_up.step == 8
