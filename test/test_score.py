"""The score benchmark: metric definitions, the disturbance harness, the command line."""
import json
import math
import re

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig, read_params_file
from rotpend_ros.core.control.integral_lqr import design_integral_lqr
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.studies.closed_loop import run_closed_loop
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.score.cases import Case, case_configs, case_seed, make_cases
from rotpend_ros.core.score.conditions import condition, CONDITIONS, Disturbance, label
from rotpend_ros.core.score.disturbed import DisturbedSimulator
from rotpend_ros.core.score.errors import ScoreError
from rotpend_ros.core.score.metrics import performance
from rotpend_ros.core.score.presets import (controller_overrides, default_controllers,
                                            read_presets)
from rotpend_ros.core.score.runner import run_case
from rotpend_ros.tools import score as score_tool
from rotpend_ros.ros.paths import config_file

pytestmark = pytest.mark.unit

VALUES = read_params_file(config_file('furuta.yaml'))
PRESETS = read_presets(config_file('controllers'))
#: case_seed(0, 'model +-20 %', 0): the draws the published tables were made with
MODEL_20_FIRST_SEED = 787602767


def named(*names: str) -> dict:
    """The presets called ``names``, as make_cases takes them."""
    return {n: PRESETS[n] for n in names}


def synthetic(n: int = 1001, dt: float = 0.01):
    """10 s: pendulum 10 deg off until 2 s then 1 deg; arm 5 deg until 4 s then 1 deg;
    balance from 1.5 s; 1 V everywhere except one 0.5 V step at 9.5 s."""
    t = np.arange(n) * dt
    x = np.zeros((n, 4))
    x[:, 1] = np.radians(np.where(t < 2.0 - 1e-9, 10.0, 1.0))
    x[:, 0] = np.radians(np.where(t < 4.0 - 1e-9, -5.0, 1.0))
    volts = np.ones(n)
    volts[t >= 9.5 - 1e-9] = 1.5
    modes = np.where(t < 1.5 - 1e-9, 'swing_up', 'balance')
    return t, x, volts, modes


def test_metrics_on_a_synthetic_trace():
    t, x, volts, modes = synthetic()
    p = performance(t, x, volts, modes, np.array([0.0]), 0.01)
    assert p.success
    assert p.settle_s == pytest.approx(2.0)
    assert p.balance_s == pytest.approx(1.5)
    assert p.peak_volts == pytest.approx(1.5)
    # 950 samples of 1 V and 51 of 1.5 V, 0.01 s each
    assert p.energy == pytest.approx((950 * 1.0 + 51 * 2.25) * 0.01)
    # one 0.5 V step among the 850 changes inside balance
    assert p.smoothness == pytest.approx(math.sqrt(0.25 / 850))
    assert p.max_step_steady == pytest.approx(0.5)
    assert p.arm_excursion_deg == pytest.approx(5.0)
    assert p.arm_return_s == pytest.approx(4.0 - 1.5)
    assert p.rms_pendulum_deg == pytest.approx(1.0)
    assert p.arm_error_deg == pytest.approx(1.0)
    # the last 2 s, (8, 10]: 149 samples of 1 V, 51 of 1.5 V
    assert p.rms_volts == pytest.approx(math.sqrt((149 + 51 * 2.25) / 200))


def test_a_short_hold_a_late_excursion_or_a_fault_is_no_success():
    t, x, volts, modes = synthetic()
    late = x.copy()
    late[t > 6.0, 1] = np.radians(3.0)  # out of tolerance from 6 s: held only after never
    p = performance(t, late, volts, modes, np.array([0.0]), 0.01)
    assert not p.success and p.settle_s is None and p.rms_pendulum_deg is None
    short = x.copy()
    short[t < 5.5, 1] = np.radians(10.0)  # held 4.5 s < 5 s
    p = performance(t, short, volts, modes, np.array([0.0]), 0.01)
    assert not p.success and p.settle_s == pytest.approx(5.5)
    faulted = modes.copy()
    faulted[-1] = 'fault'
    assert not performance(t, x, volts, faulted, np.array([0.0]), 0.01).success
    # the target wraps: 2 pi + 1 deg is 1 deg from upright
    wrapped = x.copy()
    wrapped[:, 1] += 2.0 * math.pi
    assert performance(t, wrapped, volts, modes, np.array([0.0]), 0.01).success


def simulator(d: Disturbance, seed: int = 3) -> tuple[RigConfig, DisturbedSimulator]:
    cfg, plant_cfg = case_configs(VALUES, PRESETS['energy_lqr'], d, seed)
    timing = cfg.timing()
    sim = DisturbedSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt, cfg.initial_state(),
                             timing.command_delay_samples, timing.substeps, d, seed)
    return cfg, sim


@pytest.mark.parametrize('extra', [0, 1, 3])
def test_extra_delay_reaches_the_plant_that_many_samples_later(extra):
    _, sim = simulator(Disturbance(extra_delay=extra))
    applied = []
    for _ in range(6):
        sim.advance(2.0)
        applied.append(sim.applied)
    assert applied == [0.0] * (1 + extra) + [2.0] * (5 - extra)


def test_actuator_lag_is_a_first_order_response():
    tau = 0.01
    cfg, sim = simulator(Disturbance(actuator_lag_s=tau))
    applied = []
    for _ in range(8):
        sim.advance(1.0)
        applied.append(sim.applied)
    # one sample of transport delay, then the held output of the filter: 1 - exp(-k dt / tau)
    want = [0.0, 0.0] + [1.0 - math.exp(-k * cfg.dt / tau) for k in range(1, 7)]
    assert applied == pytest.approx(want)


def test_torque_noise_reaches_the_arm_torque():
    _, sim = simulator(Disturbance(torque_noise=0.02))
    torques = []
    for _ in range(400):
        sim.advance(0.0)
        torques.append(sim.rig.extra_torque)
        # what the plant integrates (and joint_states' effort reports) includes it
        assert sim.rig.torque(sim.x, 0.0) == pytest.approx(sim.rig.extra_torque)
    assert np.std(torques) == pytest.approx(0.02, rel=0.2)
    _, quiet = simulator(Disturbance())
    assert isinstance(quiet.rig, FastRig)  # the compiled plant: no torque term to add


def test_the_compiled_plant_and_law_run_the_reference_case():
    """run_case steps the compiled plant with the float law; both give the reference's run."""
    case = Case(VALUES, 'robust', PRESETS['robust'], 'nominal', Disturbance(), 0, 0, 1.6,
                keep_trace=True)
    fast = run_case(case).trace
    cfg, plant_cfg = case_configs(VALUES, PRESETS['robust'], Disturbance(), 0)
    controller = cfg.controller_core(cfg.rig())
    controller.enable(True)
    timing = cfg.timing()
    sim = PlantSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt, cfg.initial_state(),
                         timing.command_delay_samples, timing.substeps)
    reference = run_closed_loop(sim, controller, 1.6).arrays()
    assert 'balance' in set(reference['mode'])  # the catch and the observer are exercised
    assert list(fast['mode']) == list(reference['mode'])
    assert np.allclose(fast['volts'], reference['volts'], atol=1e-8)
    assert np.allclose(fast['x'], reference['x'], atol=1e-9)


def test_encoder_and_velocity_noise_reach_the_measurements():
    cfg, sim = simulator(Disturbance(encoder_noise_counts=2.0, velocity_noise=0.5))
    step = 2.0 * math.pi / cfg.values['sensing.counts_per_rev']
    samples = [sim.sample() for _ in range(2000)]  # the plant at rest: all spread is noise
    positions = np.array([s.position for s in samples])
    velocities = np.array([s.velocity for s in samples])
    counts = (positions - np.array([0.0, math.pi])) / step
    assert np.allclose(counts, np.round(counts))  # still whole encoder counts
    assert np.std(counts, axis=0) == pytest.approx([2.0, 2.0], rel=0.15)
    assert np.std(velocities - velocities.mean(axis=0), axis=0).min() > 0.4
    _, quiet = simulator(Disturbance())
    assert np.all(quiet.sample().position == np.array([0.0, math.pi]))


def test_a_host_stall_keeps_samples_from_the_controller_and_the_command_on_the_plant():
    cfg, plant_cfg = case_configs(VALUES, PRESETS['energy_lqr'], Disturbance(), 0)
    d = Disturbance(stall_every_s=0.05, stall_max_s=0.02)
    timing = cfg.timing()
    sim = DisturbedSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt, cfg.initial_state(),
                             timing.command_delay_samples, timing.substeps, d, 3)

    class Counting:
        """A controller that answers sample k with k mV and counts its calls."""
        mode = Mode.SWING_UP
        calls = 0

        told = 0

        def update(self, x, dt):
            self.calls += 1
            return 0.001 * self.calls

        def missed(self, samples):
            assert samples > 0
            self.told += samples

    law = Counting()
    trace = run_closed_loop(sim, law, 4.0, sim.delivered).arrays()
    n = len(trace['t'])
    held = np.diff(trace['volts']) == 0.0
    assert 0.05 < held.mean() < 0.6 and law.calls == n - np.count_nonzero(held)
    # every missed sample is told with the next delivered one (a stall at the end is not)
    assert n - law.calls - round(0.02 / cfg.dt) <= law.told <= n - law.calls
    runs = np.diff(np.flatnonzero(np.concatenate([[True], ~held, [True]])))
    assert runs.max() <= round(0.02 / cfg.dt) + 1  # the last answer, then the stall
    assert np.all(np.diff(trace['volts']) >= 0.0)  # the plant keeps the last command
    quiet = DisturbedSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt,
                               cfg.initial_state(), timing.command_delay_samples,
                               timing.substeps, Disturbance(), 3)
    assert all(quiet.delivered() for _ in range(1000))


def test_a_plant_burst_holds_the_plants_command_while_the_controller_answers_every_sample():
    cfg, sim = simulator(Disturbance(burst_every_s=0.05, burst_max_s=0.02))
    answers, applied = [], []
    for k in range(2000):
        sim.sample()
        answers.append(0.001 * (k + 1))  # the controller answers every sample, k mV
        sim.advance(answers[-1])
        applied.append(sim.applied)
    applied = np.array(applied[1:])  # one sample of command delay
    answers = np.array(answers[:-1])
    held = applied != answers
    assert 0.05 < held.mean() < 0.6
    runs = np.diff(np.flatnonzero(np.concatenate([[True], ~held, [True]])))
    assert runs.max() <= round(0.02 / cfg.dt)  # at most a burst's samples are held
    # Inside a burst the plant keeps the command it had; the burst's last answer gets through.
    assert np.all(np.diff(applied) >= 0.0) and np.all(np.isin(applied, answers))


def test_jitter_varies_the_sample_interval_around_the_period():
    cfg, sim = simulator(Disturbance(jitter_s=0.0003))
    stamps = []
    for _ in range(500):
        sim.advance(0.0)
        stamps.append(sim.t)
    intervals = np.diff(stamps)
    assert np.std(intervals) == pytest.approx(0.0003, rel=0.2)
    assert np.mean(intervals) == pytest.approx(cfg.dt, rel=0.02)


def test_model_error_perturbs_the_plant_only_and_the_rate_reaches_the_design():
    cfg, plant_cfg = case_configs(VALUES, PRESETS['energy_lqr'], Disturbance(model_spread=0.2), 5)
    assert cfg.values['plant.m2'] == VALUES['plant.m2']  # the design sees the nominal model
    keys = ('plant.m2', 'plant.l21', 'actuator.k_t')
    ratios = [plant_cfg.values[k] / cfg.values[k] for k in keys]
    assert all(0.8 <= r <= 1.2 for r in ratios) and any(abs(r - 1.0) > 1e-3 for r in ratios)
    slow, _ = case_configs(VALUES, PRESETS['energy_lqr'], Disturbance(sample_rate_hz=250.0), 5)
    assert slow.dt == pytest.approx(1.0 / 250.0)


def test_every_controller_meets_the_same_draws():
    cases = make_cases(VALUES, named('energy_lqr', 'smooth'),
                       ['model_20', 'delay_2'], 3, 7, 8.0, 10.0)
    by = {}
    for c in cases:
        by.setdefault(c.controller, []).append((c.condition, c.draw, c.seed))
    assert by['energy_lqr'] == by['smooth']
    assert len(by['energy_lqr']) == 1 + 3 + 1  # nominal, three model draws, one delay run


def test_benchmarks_of_other_seeds_or_other_condition_lists_share_no_draw():
    def seeds(seed, conditions):
        return {(c.condition, c.seed) for c in make_cases(VALUES, named('energy_lqr'), conditions,
                                                          100, seed, 8.0, 10.0)
                if c.condition != 'nominal'}
    model = seeds(0, ['model_20'])
    assert len(model) == 100
    for other in (3, 7):
        assert not {s for _, s in model} & {s for _, s in seeds(other, ['model_20'])}
    # the same draws whatever else runs
    both = seeds(0, ['encoder_noise', 'model_20'])
    assert {(c, s) for c, s in both if c == 'model_20'} == model


def test_every_condition_has_a_name_a_shell_takes_and_a_label_for_the_tables():
    assert list(CONDITIONS)[:5] == ['model_30', 'model_20', 'model_10', 'model_5',
                                    'encoder_noise']
    assert {'delay_2', 'rate_250', 'host_stalls'} <= set(CONDITIONS)
    for name, row in CONDITIONS.items():
        assert re.fullmatch(r'[a-z][a-z0-9_]*', name) and row.name == name
        assert condition(name) is row and label(name) == row.label and row.label != name
    assert label('nominal') == 'nominal'
    assert len({row.label for row in CONDITIONS.values()}) == len(CONDITIONS)


def test_a_conditions_draws_are_tagged_by_its_label():
    """The seeds of a condition's draws come from its label, so the tables' draws are those
    of the label (pinned: the first draw of model +-20 % at seed 0)."""
    cases = make_cases(VALUES, named('energy_lqr'), ['model_20'], 2, 0, 1.0, 1.0)
    assert [c.seed for c in cases[1:]] == [case_seed(0, 'model +-20 %', i) for i in range(2)]
    assert cases[1].seed == MODEL_20_FIRST_SEED


def test_unknown_names_are_refused():
    with pytest.raises(ScoreError, match='unknown controller'):
        controller_overrides('nope', PRESETS)
    with pytest.raises(ScoreError, match='unknown condition'):
        make_cases(VALUES, named('energy_lqr'), ['earthquake'], 1, 0, 1.0, 1.0)
    with pytest.raises(ScoreError, match=r"'delay_4' \(closest: 'delay_\d'\); choose from "
                       'model_30, model_20, '):
        condition('delay_4')


def test_double_rigs_run_their_configured_controller_and_refuse_a_furuta_design():
    values = read_params_file(config_file('double_parallel_strong.yaml'))
    with pytest.raises(ScoreError, match='weighs 4 states'):
        make_cases(values, named('robust'), [], 1, 0, 1.0, 1.0)
    assert default_controllers(PRESETS, values) == ['configured']
    cases = make_cases(values, named('configured'), ['model_10'], 2, 0, 1.0, 1.0)
    assert [(c.controller, c.condition) for c in cases] == [
        ('configured', 'nominal'), ('configured', 'model_10'),
        ('configured', 'model_10')]
    # A switch of the model (paper_inertia_terms) is not scaled by a model draw.
    cfg, plant_cfg = case_configs(values, PRESETS['configured'], Disturbance(model_spread=0.1), 3)
    assert plant_cfg.values['plant.paper_inertia_terms'] is False
    ratios = [plant_cfg.values[k] / cfg.values[k] for k in ('plant.m1', 'actuator.k_m')]
    assert all(0.9 <= r <= 1.1 for r in ratios) and any(abs(r - 1.0) > 1e-3 for r in ratios)


def test_score_of_a_double_rig_from_the_command_line(tmp_path, capsys):
    out = tmp_path / 's.json'
    assert score_tool.main(['--config', 'double_serial', '--condition', 'model_5',
                            '--draws', '1', '--duration', '3', '--nominal-duration', '3',
                            '--workers', '1', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert '## double_serial' in text and 'configured' in text and 'model +-5 %' in text
    assert 'configured' in json.loads(out.read_text())['rigs']['double_serial']['nominal']


@pytest.mark.parametrize('args, message', [
    (['--config', 'no_such_rig'], "unknown rig 'no_such_rig'"),
    (['--controller', 'no_such_law'], "unknown controller 'no_such_law'"),
    (['--draws', '0'], '--draws must be at least 1'),
    (['--condition', 'model20'], "unknown condition 'model20' (closest: 'model_20')"),
    (['--condition', 'model +-20 %'], "unknown condition 'model +-20 %'"),
    (['--controller', 'robst'], "unknown controller 'robst' (closest: 'robust')"),
])
def test_score_refuses_bad_names_with_a_message(args, message, capsys, tmp_path):
    assert score_tool.main(args + ['--out', str(tmp_path / 's.json')]) == 1
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def test_a_nominal_case_reaches_balance():
    outcome = run_case(Case(VALUES, 'energy_lqr', PRESETS['energy_lqr'], 'nominal',
                            Disturbance(), 0, 0, 2.0))
    assert outcome.performance.balance_s is not None and outcome.performance.balance_s < 2.0


def test_integral_action_removes_the_arm_offset_of_a_constant_disturbance():
    cfg = RigConfig(VALUES)
    rig = cfg.rig()
    law = design_integral_lqr(rig, np.array([0.0, 0.0]), cfg.q_weights(), 5.0, cfg.dt, 1,
                              20.0, integral_limit=100.0)
    plain = cfg.design(rig)
    final = {}
    for name, balance in (('integral', law), ('plain', plain)):
        x, previous = np.zeros(4), 0.0
        for _ in range(10000):  # 20 s of the linear design model, 0.3 V disturbance
            volts = balance.command(x, previous)
            x = plain.a_d @ x + plain.b_d[:, 0] * (previous + 0.3)
            previous = volts
        final[name] = x[0]
    assert abs(final['integral']) < 1e-4
    assert abs(final['plain']) > 1e-3  # without the integrator the arm parks off zero
    law.reset()
    assert law.integral == 0.0


def test_the_observer_engages_once_the_catch_is_close():
    values = {**VALUES, 'controller.observer': True,
              'controller.observer_coordinates': 'absolute',
              'controller.observer_engage_deg': 3.0}
    controller = RigConfig(values).controller_core()
    controller.enable(True)
    far = np.array([0.2, math.radians(10.0), 0.0, 0.0])
    controller.update(far, 0.002)
    assert controller.mode.value == 'balance' and not controller.observer_engaged
    # before engagement the LQR acts on the measurement itself
    first = controller.update(far, 0.002)
    assert np.isfinite(first) and not controller.observer_engaged
    controller.update(np.array([0.2, math.radians(1.0), 0.0, 0.0]), 0.002)
    assert controller.observer_engaged
    always = RigConfig({**values, 'controller.observer_engage_deg': 0.0}).controller_core()
    always.enable(True)
    always.update(far, 0.002)
    assert always.mode.value == 'balance' and always.observer_engaged


@pytest.mark.parametrize('coordinates, saturated', [('absolute', True), ('reference', False)])
def test_the_absolute_filter_predicts_with_the_command_actually_sent(coordinates, saturated):
    values = {**VALUES, 'controller.observer': True, 'controller.friction_compensation': 0.0,
              'controller.observer_coordinates': coordinates}
    controller = RigConfig(values).controller_core()
    controller.enable(True)
    x = np.array([0.0, math.radians(19.0), 0.0, 0.0])
    controller.update(x, 0.002)
    volts = controller.update(x, 0.002)
    assert abs(volts) == pytest.approx(10.0)  # a 19 deg error saturates the amplifier
    # absolute: the filter's model input is the command sent; reference: the unsaturated LQR
    assert (controller.previous_lqr == pytest.approx(volts)) == saturated
    assert abs(controller.previous_lqr) >= 10.0 - 1e-9


def test_presets_are_params_files_a_node_takes_beside_its_rig(tmp_path):
    """config/controllers/*.yaml: each loads beside furuta.yaml as a node would take both
    (--params-file twice), and the Furuta rig's defaults are every preset written for it."""
    assert set(PRESETS) == {'energy_lqr', 'observed', 'smooth', 'robust', 'planned',
                            'multi_model', 'configured'}
    assert PRESETS['configured'] == {}
    for name, overrides in PRESETS.items():
        cfg = RigConfig({**VALUES, **overrides})
        assert all(cfg.values[k] == v for k, v in overrides.items()), name
    assert sorted(default_controllers(PRESETS, VALUES)) == sorted(set(PRESETS) - {'configured'})
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ScoreError, match='no controller presets'):
        read_presets(tmp_path / 'empty')
