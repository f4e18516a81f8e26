"""The fast core (rotpend_ros.core.compiled) against the reference models and simulator."""
import math

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.control.swing_up import arm_torque_for_acceleration
from rotpend_ros.core.compiled.batch import BatchSimulation, run_batch
from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.compiled.loop import fast_path_applies, run_closed_loop_fast
from rotpend_ros.core.compiled.montecarlo import monte_carlo_batched, perturbed_config
from rotpend_ros.core.compiled.rig import FastRig, pack
from rotpend_ros.core.studies.montecarlo import perturbed_values, simulate
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.studies.closed_loop import run_closed_loop

# Every plant type and both actuators (double_parallel*: DC motor; others: current amplifier).
CONFIGS = ['furuta', 'double_parallel', 'double_parallel_strong', 'double_serial']


def random_rig(name: str, rng: np.random.Generator) -> Rig:
    """The configured rig with every physical parameter off by up to 20 %, and friction on."""
    cfg = RigConfig.from_file(f'config/{name}.yaml')
    cfg = perturbed_config(cfg, perturbed_values(cfg, rng, 0.2))
    coulomb = {'furuta': {}, 'double_serial': {'plant__arm_coulomb': 0.01,
                                               'plant__rod_coulomb': 1e-3}}
    return cfg.with_values(**coulomb.get(name, {'plant__disc_coulomb': 0.01,
                                                'plant__pendulum_coulomb': 1e-3})).rig()


def random_states(rng: np.random.Generator, n: int, count: int = 200) -> np.ndarray:
    """Angles over several turns, rates up to 30 rad/s (friction's tanh both ways)."""
    return np.hstack([rng.uniform(-8.0, 8.0, (count, n)), rng.uniform(-30.0, 30.0, (count, n))])


def close(a, b):
    """Within 1e-12 of the reference, relative to the reference's size (at least 1)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))) < 1e-12


@pytest.mark.unit
@pytest.mark.parametrize('name', CONFIGS)
def test_fast_derivative_and_step_equal_the_reference(name):
    rng = np.random.default_rng(CONFIGS.index(name))
    for _ in range(3):
        rig = random_rig(name, rng)
        fast = FastRig.from_rig(rig)
        for x in random_states(rng, rig.n_dof):
            volts = float(rng.uniform(-1.5, 1.5) * rig.voltage_limit)  # clamping too
            assert close(fast.derivative(x, volts), rig.derivative(x, volts))
            assert close(fast.derivative(x, volts, friction=False),
                         rig.derivative(x, volts, friction=False))
            assert close(fast.step(x, volts, 0.002, 4), rig.step(x, volts, 0.002, 4))
            accel = float(rng.uniform(-50.0, 50.0))
            assert math.isclose(fast.torque_for_arm_acceleration(x, accel),
                                arm_torque_for_acceleration(rig.plant, x, accel),
                                rel_tol=1e-12, abs_tol=1e-12)
            for index in range(1, rig.n_dof):
                energy, gain = fast.energy_and_gain(x, index)
                assert math.isclose(energy, rig.plant.pendulum_energy(x, index),
                                    rel_tol=1e-12, abs_tol=1e-12)
                if hasattr(rig.plant, 'energy_input_gain'):  # the double rigs'
                    assert math.isclose(gain, rig.plant.energy_input_gain(x, index),
                                        rel_tol=1e-12, abs_tol=1e-12)


@pytest.mark.unit
def test_warm_up_loads_every_kernel():
    from rotpend_ros.core.compiled import kernels
    kernels.warm_up()  # raises on a singular mass matrix or a kernel that does not compile
    for f in (kernels.derivative, kernels.integrate, kernels.integrate_batch,
              kernels.torque_for_arm_acceleration):
        assert f.signatures, f


@pytest.mark.unit
def test_the_fast_rig_refuses_a_plant_without_a_kernel():
    rig = RigConfig.from_file('config/furuta.yaml').rig()
    rig.plant = object()
    with pytest.raises(TypeError, match='no compiled kernel for plant object'):
        pack(rig)


# Furuta and parallel from hanging (swing-up and catch inside the run); serial near upright,
# whose swing-up plan would take seconds to make.
STARTS = {'furuta': None, 'double_parallel_strong': None,
          'double_serial': [0.0, 0.05, -0.04, 0.0, 0.0, 0.0]}


@pytest.mark.unit
@pytest.mark.parametrize('name', list(STARTS))
def test_the_batch_equals_single_simulations_draw_by_draw(name):
    cfg = RigConfig.from_file(f'config/{name}.yaml')
    if name == 'furuta':  # noisy encoders: each draw keeps its own seeded noise stream
        cfg = cfg.with_values(sensing__noise_std_rad=1e-3)
    rng = np.random.default_rng(7)
    rigs = [FastRig.from_rig(perturbed_config(cfg, perturbed_values(cfg, rng, 0.2)).rig())
            for _ in range(3)]
    x0 = cfg.initial_state() if STARTS[name] is None else np.array(STARTS[name])
    timing = cfg.timing()
    duration = 2.0

    def controller():
        c = cfg.controller_core(cfg.rig())
        c.enable(True)
        return c

    batch = run_batch(BatchSimulation(rigs, cfg.sensing(), cfg.dt, x0,
                                      timing.command_delay_samples, timing.substeps),
                      [controller() for _ in rigs], duration)
    modes = set()
    for rig, got in zip(rigs, batch):
        want = run_closed_loop(cfg.plant_simulator(x0, rig), controller(),
                               duration).arrays()
        assert set(got) == set(want)
        for key in want:
            assert np.array_equal(got[key], want[key]), key
        modes |= set(want['mode'])
    # Within 2 s the Furuta pendulum is caught and the serial rods balance; the parallel
    # double pendulum is still pumping energy.
    assert ('balance' in modes) == (name != 'double_parallel_strong')


def _sim_state(sim):
    est = sim.estimator.velocity
    return (sim.x.tolist(), sim.t, sim.steps, sim.applied, list(sim._queue),
            sim.commands_rejected, sim.commands_clamped, est._last.tolist(), est._last_t,
            est.velocity.tolist())


@pytest.mark.unit
@pytest.mark.parametrize('name', list(STARTS))
def test_the_float_loop_equals_run_closed_loop_bit_for_bit(name):
    cfg = RigConfig.from_file(f'config/{name}.yaml')
    x0 = cfg.initial_state() if STARTS[name] is None else np.array(STARTS[name])
    rig = FastRig.from_rig(cfg.rig())
    runs, sims = [], []
    for run in (run_closed_loop, run_closed_loop_fast):
        c = FastSwitchingController.from_controller(cfg.controller_core(cfg.rig()))
        c.enable(True)
        sim = cfg.plant_simulator(x0, rig)
        pattern = iter([True, True, False] * 10_000)  # a host that misses every third sample
        runs.append(run(sim, c, 2.0, lambda: next(pattern)).arrays())
        runs.append(run(sim, c, 0.5).arrays())  # and goes on from where the first run left
        sims.append(_sim_state(sim))
    assert fast_path_applies(sim)
    for want, got in ((runs[0], runs[2]), (runs[1], runs[3])):
        assert set(got) == set(want)
        for key in want:
            assert got[key].dtype == want[key].dtype, key
            assert np.array_equal(got[key], want[key]), key
    assert sims[0] == sims[1]


@pytest.mark.unit
def test_the_float_loop_leaves_what_it_cannot_take_to_run_closed_loop():
    cfg = RigConfig.from_file('config/furuta.yaml')
    assert not fast_path_applies(cfg.plant_simulator())  # the reference rig
    noisy = cfg.with_values(sensing__noise_std_rad=0.001)
    sim = noisy.plant_simulator(None, FastRig.from_rig(noisy.rig()))
    assert not fast_path_applies(sim)
    c = noisy.controller_core()
    c.enable(True)
    want_c = noisy.controller_core()
    want_c.enable(True)
    got = run_closed_loop_fast(sim, c, 0.2).arrays()
    want = run_closed_loop(noisy.plant_simulator(None, FastRig.from_rig(noisy.rig())), want_c,
                           0.2).arrays()
    assert np.array_equal(got['measured'], want['measured'])


@pytest.mark.unit
def test_a_faulting_draw_ends_its_trace_like_the_single_run():
    cfg = RigConfig.from_file('config/furuta.yaml').with_values(
        controller__arm_hard_limit=0.05, controller__arm_soft_limit=0.02)
    rigs = [FastRig.from_rig(cfg.rig()) for _ in range(2)]
    x0 = np.array([[0.0, math.pi, 0.0, 0.0], [0.04, 0.1, 0.0, 0.0]])
    timing = cfg.timing()
    controllers = [cfg.controller_core(cfg.rig()) for _ in rigs]
    for c in controllers:
        c.enable(True)
    batch = run_batch(BatchSimulation(rigs, cfg.sensing(), cfg.dt, x0,
                                      timing.command_delay_samples, timing.substeps),
                      controllers, 3.0)
    for i, got in enumerate(batch):
        c = cfg.controller_core(cfg.rig())
        c.enable(True)
        want = run_closed_loop(cfg.plant_simulator(x0[i], rigs[i]), c,
                               3.0).arrays()
        assert len(got['t']) == len(want['t'])
        for key in want:
            assert np.array_equal(got[key], want[key]), key
    assert batch[0]['mode'][-1] == 'fault' and len(batch[0]['t']) < 1500
    c = cfg.controller_core(cfg.rig())
    c.enable(True)
    fast = run_closed_loop_fast(cfg.plant_simulator(x0[0], rigs[0]), c, 3.0).arrays()
    for key in fast:
        assert np.array_equal(fast[key], batch[0][key]), key


@pytest.mark.slow
def test_the_batched_monte_carlo_matches_the_reference_study():
    cfg = RigConfig.from_file('config/furuta.yaml')
    fast = monte_carlo_batched(cfg, draws=3, spread=0.2, seed=4, duration=4.0)
    rng = np.random.default_rng(4)
    for draw in fast:
        factors = perturbed_values(cfg, rng, 0.2)
        assert draw.factors == factors
        # The reference rig, not the fast one: summaries of the same runs agree.
        want = simulate(cfg, perturbed_config(cfg, factors), 4.0)
        assert draw.summary.time_to_balance_s == pytest.approx(want.time_to_balance_s,
                                                               abs=0.01)


@pytest.mark.unit
@pytest.mark.parametrize('name', list(STARTS))
def test_the_fast_controller_commands_what_the_reference_does(name):
    """Replay a reference closed loop's measured states through both controllers."""
    cfg = RigConfig.from_file(f'config/{name}.yaml')
    x0 = cfg.initial_state() if STARTS[name] is None else np.array(STARTS[name])
    rig = FastRig.from_rig(cfg.rig())
    reference = cfg.controller_core(cfg.rig())
    reference.enable(True)
    run = run_closed_loop(cfg.plant_simulator(x0, rig), reference, 3.0).arrays()
    ref, fast = cfg.controller_core(cfg.rig()), cfg.controller_core(cfg.rig())
    fast = FastSwitchingController.from_controller(fast)
    law = getattr(fast.swing_up, 'fallback', fast.swing_up)  # a planned law's energy fallback
    assert type(law).__name__.startswith('Fast')
    for c in (ref, fast):
        c.enable(True)
    for measured in run['measured']:
        want = ref.update(measured, cfg.dt)
        got = fast.update(measured, cfg.dt)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert fast.mode == ref.mode
        assert fast.arm_reference == pytest.approx(ref.arm_reference, rel=1e-12, abs=1e-15)
    assert {'swing_up', 'balance'} <= set(run['mode']) or name != 'furuta'
    # A non-finite state and the hard arm limit latch the same faults.
    for bad in ([math.nan] + [0.0] * (2 * cfg.n_dof - 1), [2000.0] + [0.0] * (2 * cfg.n_dof - 1)):
        for c in (ref, fast):
            c.enable(True)
            assert c.update(np.array(bad), cfg.dt) == 0.0
        assert fast.mode == ref.mode == Mode.FAULT and fast.fault_reason == ref.fault_reason
