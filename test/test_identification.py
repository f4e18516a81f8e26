"""Identification core, without ROS.

A Furuta plant whose parameters are off from config/furuta.yaml by 10-30 % each (seeded) is
simulated by the core simulator with the contract's sensing (2048-count encoders, the velocity
estimator, one sample of command delay); the excitation experiments run in that loop and the
fit is checked against the truth.
"""
import math

import numpy as np
import pytest
import yaml

from rotpend_ros.core.identification import experiments as ex
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification import decay
from rotpend_ros.core.identification.fit import identify
from rotpend_ros.core.identification.regressor import (MECHANICAL, base_parameters,
                                                       base_values, joint_torques,
                                                       plant_type_of, regressor)
from rotpend_ros.core.identification.recorded import (IdentificationError, Trajectory,
                                                      differentiate)
from rotpend_ros.core.identification.validation import fit_metrics, identified_config, validate
from rotpend_ros.core.identification.writer import write_identified, yaml_float

pytestmark = pytest.mark.slow  # identification studies: seconds of simulation each

CONFIGS = ('config/furuta.yaml', 'config/double_parallel.yaml', 'config/double_serial.yaml',
           'config/double_parallel_strong.yaml')
#: what the rig differs in from config/furuta.yaml (each off by 10-30 %)
OFF_MODEL = ('plant.m2', 'plant.l21', 'plant.i2x', 'plant.i2z', 'plant.i1z', 'actuator.k_a',
             'plant.arm_coulomb', 'plant.motor_coulomb', 'plant.pendulum_viscous',
             'plant.pendulum_coulomb')
SEED = 3


def off_model(cfg: RigConfig, seed: int) -> dict:
    """Each OFF_MODEL value times 1 +- U(0.1, 0.3), seeded."""
    rng = np.random.default_rng(seed)
    return {k: cfg.values[k] * (1.0 + rng.uniform(0.1, 0.3) * rng.choice([-1.0, 1.0]))
            for k in OFF_MODEL}


def run(true_cfg: RigConfig, experiment: ex.Experiment, max_duration: float = 120.0):
    sim = true_cfg.plant_simulator()
    traj = ex.run_experiment(sim, experiment, max_duration)
    assert experiment.status == ex.Status.DONE, experiment.message
    return traj


@pytest.fixture(scope='module')
def furuta_rig():
    """Nominal config, truth, and the recorded experiments on the off-model rig."""
    cfg = RigConfig.from_file('config/furuta.yaml')
    truth = off_model(cfg, SEED)
    true_cfg = RigConfig({**cfg.values, **truth})
    limits = ex.ExperimentLimits.from_config(cfg)
    assert (limits.voltage_limit, limits.arm_window) == (10.0, 3.0)
    nominal = cfg.rig()
    runs = [run(true_cfg, ex.FreeDecay(nominal, limits, decay_time=40.0)),
            run(true_cfg, ex.ArmChirp(nominal, limits, duration=20.0)),
            run(true_cfg, ex.FrictionSweep(nominal, limits))]
    held_out = run(true_cfg, ex.ArmPrbs(nominal, limits, duration=8.0))
    measured = {'plant.m2': truth['plant.m2'], 'plant.l21': truth['plant.l21']}
    result = identify(cfg, runs, measured=measured)
    return cfg, truth, true_cfg, runs, held_out, result


# --- filter and regressor ---------------------------------------------------------------------
def test_zero_phase_derivatives_of_a_known_signal():
    dt, w = 0.002, 2.0 * math.pi * 0.8
    t = np.arange(0.0, 10.0, dt)
    step = 2.0 * math.pi / 2048
    q = np.round(0.7 * np.sin(w * t) / step) * step  # a 2048-count encoder
    u = np.cos(w * t)
    d = differentiate(Trajectory(t, q, u, ('arm',), delay_samples=0), cutoff_hz=6.0)
    assert d.t[0] > 0.4 and d.t[-1] < 9.6  # edges trimmed
    assert np.max(np.abs(d.qd[:, 0] - 0.7 * w * np.cos(w * d.t))) < 0.02 * 0.7 * w
    assert np.max(np.abs(d.qdd[:, 0] + 0.7 * w * w * np.sin(w * d.t))) < 0.05 * 0.7 * w * w
    # The command is centred on the sample instants: no half-sample lag left.
    assert np.max(np.abs(d.volts - np.cos(w * (d.t - 0.5 * dt)))) < 2e-3


def test_command_delay_is_explicit():
    t = np.arange(5) * 0.002
    traj = Trajectory(t, np.zeros((5, 2)), [1.0, 2.0, 3.0, 4.0, 50.0], ('arm', 'pendulum'))
    assert list(traj.applied(10.0)) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert list(Trajectory(t, np.zeros((5, 2)), [1.0, 2.0, 3.0, 4.0, 50.0],
                           ('arm', 'pendulum'), delay_samples=0).applied(10.0))[-1] == 10.0


@pytest.mark.parametrize('path', CONFIGS)
def test_regressor_reproduces_the_model_torques(path):
    rig = RigConfig.from_file(path).rig()
    theta = base_values(rig)
    vector = np.array([theta[p.name] for p in base_parameters(rig)])
    n_mech = len(MECHANICAL[plant_type_of(rig.plant)])
    assert len(vector) == n_mech + (2 if 'drive_damping' in theta else 1)
    rng = np.random.default_rng(7)
    n = rig.n_dof
    q, qd, qdd = rng.uniform(-3.0, 3.0, (3, 40, n))
    volts = rng.uniform(-3.0, 3.0, 40)
    y = regressor(rig, q, qd, qdd, volts)
    for k in range(40):
        torques = joint_torques(rig.plant, q[k], qd[k], qdd[k])
        assert np.allclose(y[k, :, :n_mech] @ vector[:n_mech], torques, rtol=0, atol=1e-9)
        # With the accelerations the model itself gives, the whole regressor vanishes.
        x = np.concatenate([q[k], qd[k]])
        model_qdd = rig.derivative(x, volts[k])[n:]
        y_model = regressor(rig, q[k], qd[k], model_qdd, volts[k])[0]
        assert np.max(np.abs(y_model @ vector)) < 1e-9


# --- Furuta: the whole fit on a seeded off-model rig --------------------------------------
def test_furuta_parameters_within_tolerance_of_the_truth(furuta_rig):
    cfg, truth, _, _, _, result = furuta_rig
    print(result.summary())
    fitted = result.physical
    for key in ('plant.i2x', 'plant.i2z', 'plant.i1z', 'actuator.k_a'):
        assert fitted[key].status == 'fitted', fitted[key]
        assert fitted[key].value == pytest.approx(truth[key], rel=0.05), key
        assert abs(fitted[key].value / cfg.values[key] - 1.0) > 0.05  # it moved off nominal
    # Only arm + motor Coulomb friction is identifiable; the motor share is held.
    arm_coulomb = truth['plant.arm_coulomb'] + truth['plant.motor_coulomb'] \
        - cfg.values['plant.motor_coulomb']
    assert fitted['plant.arm_coulomb'].value == pytest.approx(arm_coulomb, rel=0.2)
    assert fitted['plant.motor_coulomb'].status == 'held'
    # The tiny pendulum friction (0.07 % of the gravity torque), from the energy rows of the
    # decay: its interval covers the truth, Coulomb within 20 %.
    for key in ('plant.pendulum_viscous', 'plant.pendulum_coulomb'):
        e = fitted[key]
        assert e.status == 'fitted' and e.low < truth[key] < e.high, (key, e)
    assert fitted['plant.pendulum_coulomb'].value == pytest.approx(
        truth['plant.pendulum_coulomb'], rel=0.2)
    # The anchor and the structural holds are reported with their reasons.
    assert 'm2 g l21' in result.anchor
    for key in ('plant.l21', 'plant.m2'):  # measured: written with the fit
        assert fitted[key].status == 'measured' and fitted[key].value == truth[key]
        assert result.updates()[key] == truth[key]
    assert 'anchor' in fitted['plant.l21'].reason
    assert fitted['plant.arm_viscous'].status == 'held'
    assert 'not resolved' in fitted['plant.arm_viscous'].reason
    assert fitted['plant.l1'].status == 'check'
    assert fitted['plant.l1'].value == pytest.approx(cfg.values['plant.l1'], rel=0.05)


def test_decay_envelope_refines_the_pendulum_friction(furuta_rig):
    """The second stage (output error on the decay envelope) takes the pendulum's friction to
    within 5 % where the energy rows alone leave up to 20 %; nothing else moves."""
    cfg, truth, _, runs, _, result = furuta_rig
    measured = {'plant.m2': truth['plant.m2'], 'plant.l21': truth['plant.l21']}
    first = identify(cfg, runs, measured=measured, decay=False)
    for key in ('plant.pendulum_viscous', 'plant.pendulum_coulomb'):
        e = result.physical[key]
        print(key, 'truth', truth[key], 'energy rows', first.physical[key].value, 'decay', e)
        assert e.status == 'fitted' and 'free-decay envelope' in e.reason
        assert e.value == pytest.approx(truth[key], rel=0.05)
        assert e.low < truth[key] < e.high
        assert abs(e.value - truth[key]) < abs(first.physical[key].value - truth[key])
    changed = {k for k in result.physical if result.physical[k] != first.physical[k]}
    assert changed == {'plant.pendulum_viscous', 'plant.pendulum_coulomb'}


def test_decay_fit_on_the_true_model_recovers_its_friction(furuta_rig):
    """With every other parameter true, the envelope fit is unbiased: 2048 counts leave noise."""
    cfg, truth, true_cfg, runs, _, _ = furuta_rig
    start = true_cfg.with_values(plant__pendulum_viscous=cfg.values['plant.pendulum_viscous'],
                                 plant__pendulum_coulomb=cfg.values['plant.pendulum_coulomb'])
    fit = decay.fit_decay(start, runs)
    assert fit is not None and fit.sources == (runs[0].source,) and fit.swings > 40
    for key, value in fit.values.items():
        assert value == pytest.approx(truth[key], rel=0.03), key
    arm = truth['plant.arm_coulomb'] + truth['plant.motor_coulomb']
    assert fit.nuisance[9][0] == pytest.approx(arm, rel=0.01)  # the arm's, as a nuisance
    # Runs without a decay (chirp, sweep) give nothing to fit.
    assert decay.fit_decay(start, runs[1:]) is None


def test_half_swing_amplitudes_of_a_quantised_decaying_swing():
    dt, w = 0.002, 2.0 * math.pi * 0.9
    t = np.arange(0.0, 12.0, dt)
    envelope = 0.8 - 0.05 * t  # Coulomb-like: a fixed loss per swing
    step = 2.0 * math.pi / 2048
    e = np.round(envelope * np.cos(w * t) / step) * step
    amplitudes, measured = decay.half_swing_amplitudes(e, dt)
    turns = np.arange(1, 22) * 0.5 / 0.9  # the 21 turning instants inside the 12 s
    expected = 0.8 - 0.05 * 0.5 * (turns[:-1] + turns[1:])
    inner = slice(2, len(expected) - 2)
    assert len(amplitudes) == len(expected) and measured.all()
    assert np.max(np.abs(amplitudes[inner] - expected[inner])) < 0.2 * step
    filled = np.zeros(len(t), dtype=bool)
    filled[int(round(turns[5] / dt))] = True  # a lost sample at a turning point
    _, measured = decay.half_swing_amplitudes(e, dt, filled=filled)
    assert list(np.flatnonzero(~measured)) == [4, 5]


def test_intervals_shrink_with_more_data(furuta_rig):
    cfg, truth, _, runs, _, result = furuta_rig
    measured = {'plant.m2': truth['plant.m2'], 'plant.l21': truth['plant.l21']}
    fewer = identify(cfg, runs[1:], measured=measured)
    assert result.physical['plant.i1z'].half_width < fewer.physical['plant.i1z'].half_width


def test_gain_anchor_fits_the_pendulum_geometry(furuta_rig):
    cfg, truth, _, runs, _, _ = furuta_rig
    measured = {'plant.m2': truth['plant.m2'], 'actuator.k_a': truth['actuator.k_a']}
    result = identify(cfg, runs, anchor='gain', measured=measured)
    assert result.physical['plant.l21'].value == pytest.approx(truth['plant.l21'], rel=0.05)
    assert result.physical['plant.i2x'].value == pytest.approx(truth['plant.i2x'], rel=0.05)
    assert result.physical['actuator.k_a'].status == 'measured'
    assert result.physical['actuator.k_t'].status == 'held'
    # The pendulum anchor with K_A measured fits K_T instead.
    measured = {'plant.m2': truth['plant.m2'], 'plant.l21': truth['plant.l21'],
                'actuator.k_a': truth['actuator.k_a']}
    result = identify(cfg, runs, measured=measured, fit_gain='k_t')
    k_t = result.physical['actuator.k_t']
    assert k_t.status == 'fitted' and k_t.value == pytest.approx(cfg.values['actuator.k_t'],
                                                                 rel=0.05)
    assert result.physical['actuator.k_a'].status == 'measured'


def test_identified_model_fits_held_out_data_better_than_nominal(furuta_rig):
    cfg, _, true_cfg, _, held_out, result = furuta_rig
    identified = identified_config(cfg, result)
    assert validate(cfg, result, [held_out]) == {held_out.source: fit_metrics(
        identified.rig(), held_out, cfg.timing().substeps)}
    assert 'validation on arm_prbs' in result.summary()
    substeps = cfg.timing().substeps
    for horizon in (None, 2.0):
        good = fit_metrics(identified.rig(), held_out, substeps, horizon=horizon)
        nominal = fit_metrics(cfg.rig(), held_out, substeps, horizon=horizon)
        print(horizon, 'identified', good, 'nominal', nominal)
        assert good['pendulum vaf_percent'] > 99.0 and good['arm vaf_percent'] > 99.0
        assert good['pendulum nrmse'] < 0.2 * nominal['pendulum nrmse']
        assert good['arm nrmse'] < 0.5 * nominal['arm nrmse']


def test_written_yaml_loads_and_carries_the_fit(furuta_rig, tmp_path):
    cfg, _, _, _, _, result = furuta_rig
    out = tmp_path / 'rig.yaml'
    loaded = write_identified('config/furuta.yaml', result, out)
    again = RigConfig.from_file(out)
    for key, value in result.updates().items():
        assert again.values[key] == pytest.approx(value, rel=1e-5)
        assert loaded.values[key] == again.values[key]
    untouched = {k for k in cfg.values if k not in result.updates()}
    assert all(again.values[k] == cfg.values[k] for k in untouched)
    text = out.read_text()
    assert 'identified: 95 % interval' in text and 'free_decay' in text
    assert 'm2: ' in text and '# measured, given to the identification' in text
    assert '# counterweighted arm' in text  # the base file's comments survive
    tree = yaml.safe_load(text)
    assert tree['/**']['ros__parameters']['plant']['i2x'] == again.values['plant.i2x']
    again.controller_core()  # the controller designs on it


def test_yaml_floats_read_back_as_floats():
    for value in (1e-05, 2.5e-4, 3.0, 0.1326, 12345678.0):
        text = yaml_float(value)
        assert isinstance(yaml.safe_load(text), float) and float(text) == pytest.approx(value)


# --- bad input: a clear error, nothing written --------------------------------------------
def test_recording_of_another_plant_type_is_refused(furuta_rig, tmp_path):
    cfg, _, _, runs, _, _ = furuta_rig
    r = runs[0]
    three = Trajectory(r.t, np.column_stack([r.q, r.q[:, 1]]), r.u,
                       ('arm', 'pendulum1', 'pendulum2'), 'serial.mcap')
    with pytest.raises(IdentificationError, match='another plant type'):
        identify(cfg, [three])
    missing = Trajectory(r.t, r.q[:, :1], r.u, ('arm',), 'arm_only.mcap')
    with pytest.raises(IdentificationError, match='missing joints pendulum'):
        identify(cfg, [missing])
    parallel = RigConfig.from_file('config/double_parallel_strong.yaml')
    with pytest.raises(IdentificationError, match='pendulum1, pendulum2'):
        identify(parallel, [r])
    assert not list(tmp_path.iterdir())


def test_too_short_and_not_exciting_runs_are_refused(furuta_rig):
    cfg, _, true_cfg, runs, _, _ = furuta_rig
    r = runs[1]
    short = Trajectory(r.t[:200], r.q[:200], r.u[:200], r.joint_names, 'short.mcap')
    with pytest.raises(IdentificationError, match='too short'):
        identify(cfg, [short])
    cut = Trajectory(r.t[:2000], r.q[:2000], r.u[:2000], r.joint_names, 'cut.mcap')
    with pytest.raises(IdentificationError, match='too short: .* equations'):
        identify(cfg, [cut])
    # A pendulum swinging with the arm held by its friction: nothing excites the arm's row.
    held_arm = true_cfg.with_values(plant__arm_coulomb=1.0)
    sim = held_arm.plant_simulator(np.array([0.0, math.pi - 1.0, 0.0, 0.0]))
    t, q = [], []
    for _ in range(8000):
        s = sim.sample()
        t.append(s.t)
        q.append(s.position)
        sim.advance(0.0)
    swing = Trajectory(np.array(t), np.array(q), np.zeros(len(t)), ('arm', 'pendulum'),
                       'held_arm.mcap')
    with pytest.raises(IdentificationError, match='not exciting enough.*arm_'):
        identify(cfg, [swing])


def test_nothing_written_without_a_fit(furuta_rig, tmp_path):
    import dataclasses
    _, _, _, _, _, result = furuta_rig
    empty = dataclasses.replace(result, physical={})
    with pytest.raises(IdentificationError, match='nothing was identified'):
        write_identified('config/furuta.yaml', empty, tmp_path / 'rig.yaml')
    assert not (tmp_path / 'rig.yaml').exists()
    negative = dataclasses.replace(result.physical['plant.i2x'], value=-1.0)
    bad = dataclasses.replace(result, physical={**result.physical, 'plant.i2x': negative})
    with pytest.raises(IdentificationError, match='plant.i2x'):
        write_identified('config/furuta.yaml', bad, tmp_path / 'rig.yaml')
    assert not list(tmp_path.iterdir())


# --- experiments ----------------------------------------------------------------------------
LIMITS = ex.ExperimentLimits(10.0, arm_window=3.0, rest_samples=20)


def test_experiment_limits_are_checked():
    with pytest.raises(ValueError, match='arm_window must be positive'):
        ex.ExperimentLimits(10.0, arm_window=0.0)
    cfg = RigConfig.from_file('config/furuta.yaml')
    with pytest.raises(ValueError, match='inside the arm window'):
        ex.FrictionSweep(cfg.rig(), LIMITS, travel=5.0)
    with pytest.raises(ValueError, match='0 < f0 < f1'):
        ex.ArmChirp(cfg.rig(), LIMITS, f0_hz=3.0, f1_hz=1.0)


@pytest.mark.parametrize('name', sorted(ex.EXPERIMENTS))
def test_experiments_refuse_unless_at_rest(name):
    cfg = RigConfig.from_file('config/furuta.yaml')
    for x0, why in (([0.0, math.pi + 0.3, 0.0, 0.0], 'from hanging'),
                    ([3.5, math.pi, 0.0, 0.0], 'outside its'),
                    ([0.0, math.pi, 0.0, 1.0], 'moving')):
        sim = cfg.plant_simulator(np.array(x0))
        experiment = ex.EXPERIMENTS[name](cfg.rig(), LIMITS)
        with pytest.raises(ex.ExperimentRefused, match='refused to start'):
            ex.run_experiment(sim, experiment, 5.0)
        assert experiment.status == ex.Status.REFUSED and why in experiment.message
        assert experiment.step(1.0, x0[:2], x0[2:]) == 0.0


def test_experiment_stops_at_the_arm_window_and_on_a_fault():
    cfg = RigConfig.from_file('config/furuta.yaml')
    limits = ex.ExperimentLimits(10.0, arm_window=0.05, rest_samples=20)
    experiment = ex.ArmChirp(cfg.rig(), limits, amplitude=3.0)
    traj = ex.run_experiment(cfg.plant_simulator(), experiment, 10.0)
    assert experiment.status == ex.Status.STOPPED and 'window' in experiment.message
    assert traj.u[-1] == 0.0 and np.max(np.abs(traj.u)) > 1.0
    assert experiment.step(traj.t[-1] + 0.002, [0.0, math.pi], [0.0, 0.0]) == 0.0
    experiment = ex.ArmPrbs(cfg.rig(), LIMITS)
    sim = cfg.plant_simulator()
    volts = [experiment.step(k * 0.002, [0.0, math.pi], [0.0, 0.0]) for k in range(100)]
    assert experiment.status == ex.Status.RUNNING and max(map(abs, volts)) > 1.0
    experiment.fault('driver fault: over-current')
    assert experiment.done and 'over-current' in experiment.message
    assert experiment.step(0.3, [0.0, math.pi], [0.0, 0.0]) == 0.0
    assert sim.t == 0.0


def test_free_decay_swings_the_pendulum_then_leaves_it_alone(furuta_rig):
    cfg, _, _, runs, _, _ = furuta_rig
    decay = runs[0]
    swing = np.degrees(ex.hanging_error(decay.q[:, 1]))
    assert swing.max() > 45.0
    last = decay.t > decay.t[-1] - 10.0
    assert np.all(decay.u[last] == 0.0)
    f = ex.hanging_frequencies(cfg.rig())
    assert len(f) == 1 and 0.5 < f[0] / (2.0 * math.pi) < 1.5  # about 0.9 Hz


# --- the double rigs: the pendulum rows --------------------------------------------------------
def test_parallel_rig_pendulum_parameters():
    cfg = RigConfig.from_file('config/double_parallel_strong.yaml')
    rng = np.random.default_rng(4)
    keys = ('plant.j1', 'plant.j2', 'plant.c1', 'plant.c2', 'plant.m1', 'plant.l1', 'plant.m2',
            'plant.l2', 'plant.j0')
    truth = {k: cfg.values[k] * (1.0 + rng.uniform(0.1, 0.3) * rng.choice([-1.0, 1.0]))
             for k in keys}
    true_cfg = RigConfig({**cfg.values, **truth})
    limits = ex.ExperimentLimits(cfg.values['actuator.voltage_limit'], arm_window=3.0)
    runs = [run(true_cfg, ex.FreeDecay(cfg.rig(), limits, amplitude=6.0, decay_time=4.0)),
            run(true_cfg, ex.ArmChirp(cfg.rig(), limits, amplitude=4.0, duration=8.0))]
    measured = {k: truth[k] for k in ('plant.m1', 'plant.l1', 'plant.m2', 'plant.l2')}
    result = identify(cfg, runs, measured=measured)
    print(result.summary())
    for key in ('plant.j1', 'plant.j2', 'plant.c1', 'plant.c2'):
        assert result.physical[key].status == 'fitted'
        assert result.physical[key].value == pytest.approx(truth[key], rel=0.05), key
    # The disc row needs the motor constants: its parameters are held, with the reason.
    assert result.physical['plant.j0'].status == 'held'
    assert 'arm row' in result.physical['plant.j0'].reason
    assert result.physical['plant.disc_radius (pendulum 1)'].value == pytest.approx(
        cfg.values['plant.disc_radius'], rel=0.05)


def test_serial_rig_rod_parameters():
    cfg = RigConfig.from_file('config/double_serial.yaml')
    rng = np.random.default_rng(4)
    keys = ('plant.j1', 'plant.j2', 'plant.c1', 'plant.c2', 'plant.l1', 'plant.m2', 'plant.l2')
    truth = {k: cfg.values[k] * (1.0 + rng.uniform(0.1, 0.3) * rng.choice([-1.0, 1.0]))
             for k in keys}
    true_cfg = RigConfig({**cfg.values, **truth})
    limits = ex.ExperimentLimits(cfg.values['actuator.voltage_limit'], arm_window=3.0)
    # Small excitation: a large one throws the outer rod over the top, where the filtered
    # derivatives of the fast chaotic motion no longer fit.
    runs = [run(true_cfg, ex.FreeDecay(cfg.rig(), limits, amplitude=0.4, decay_time=5.0)),
            run(true_cfg, ex.ArmChirp(cfg.rig(), limits, amplitude=0.3, duration=10.0))]
    result = identify(cfg, runs, measured={k: truth[k] for k in ('plant.m2', 'plant.l2')})
    print(result.summary())
    fitted = result.physical
    assert fitted['plant.j2'].value == pytest.approx(truth['plant.j2'], rel=0.05)
    for key in ('plant.j1', 'plant.l1'):  # the inner rod: what these runs support
        assert fitted[key].status == 'fitted'
        assert fitted[key].value == pytest.approx(truth[key], rel=0.10), key
    assert fitted['plant.link1'].value == pytest.approx(cfg.values['plant.link1'], rel=0.10)
    assert fitted['plant.j0'].status == 'held'


def test_friction_sweep_bounds_the_arm_by_feedback_on_a_stronger_rig():
    """Legs of 2.5 rad in a 3 rad window on a rig with 30 % more torque and 30 % less arm
    friction than the model: without the bound the braking distance (about 1 rad from 8 rad/s)
    carries the arm out of its window; with it every leg brakes in time."""
    cfg = RigConfig.from_file('config/furuta.yaml')
    strong = cfg.with_values(actuator__k_a=1.3, plant__arm_coulomb=0.7 * 0.0368,
                             plant__l21=0.76 * 0.1885)
    limits = ex.ExperimentLimits(10.0, arm_window=3.0, rest_samples=20)
    bounded = ex.FrictionSweep(cfg.rig(), limits, travel=2.5)
    traj = ex.run_experiment(strong.plant_simulator(), bounded, 120.0)
    assert bounded.status == ex.Status.DONE, bounded.message
    assert np.max(np.abs(traj.q[:, 0])) < 0.95 * limits.arm_window
    unbounded = ex.FrictionSweep(cfg.rig(), limits, travel=2.5)
    unbounded.bound = math.inf
    ex.run_experiment(strong.plant_simulator(), unbounded, 120.0)
    assert unbounded.status == ex.Status.STOPPED and 'window' in unbounded.message
