"""gymnasium environments (rotpend_ros.envs): gymnasium's checker, the contract's sensing and
timing, seeding and randomisation, termination, and the package's controller as a policy."""
import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rotpend_ros.envs import RIGS, ControllerPolicy, RotaryPendulumEnv
from rotpend_ros.tools import gym_example


@pytest.mark.unit
@pytest.mark.parametrize('env_id', sorted(RIGS))
@pytest.mark.parametrize('task', ['swing_up', 'balance'])
def test_gymnasium_check_env_passes(env_id, task):
    env = gym.make(env_id, task=task, randomise=0.1, noise_std_rad=1e-3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(env.unwrapped)
    # Only the advice to normalise the action (ours is in volts, as the brief asks).
    assert [str(w.message) for w in caught if 'normalized' not in str(w.message)] == []
    env.close()


def angles(obs, n):
    return np.arctan2(obs[:n], obs[n:2 * n]).astype(float)


@pytest.mark.unit
def test_observation_is_quantised_encoders_and_filtered_rates():
    env = RotaryPendulumEnv('furuta', init_noise=0.05)
    obs, info = env.reset(seed=4)
    assert obs.shape == (7,) and obs.dtype == np.float32
    step = 2 * math.pi / env.cfg.values['sensing.counts_per_rev']
    measured = angles(obs, 2)
    counts = (measured - np.array([0.0, math.pi])) / step
    counts[1] = (counts[1] + 1024) % 2048 - 1024  # pendulum hangs near +-pi
    assert np.allclose(counts, np.round(counts), atol=1e-3)  # whole counts
    true = info['state'][:2]
    assert np.all(np.abs(((measured - true + math.pi) % (2 * math.pi)) - math.pi) <= step)
    assert not np.allclose(measured, true, atol=1e-6)  # not the true angles


@pytest.mark.unit
def test_action_takes_effect_one_sample_later_and_is_observed():
    pushed, idle = RotaryPendulumEnv('furuta'), RotaryPendulumEnv('furuta')
    pushed.reset(seed=1)
    idle.reset(seed=1)
    obs, *_ = pushed.step(np.array([5.0]))
    idle.step(np.array([0.0]))
    assert np.array_equal(pushed.sim.x, idle.sim.x)  # the first interval applied 0 V
    assert obs[-1] == pytest.approx(5.0 / pushed.voltage_limit)
    pushed.step(np.array([0.0]))
    idle.step(np.array([0.0]))
    assert pushed.sim.x[2] > idle.sim.x[2] + 1e-3  # then the arm accelerates


@pytest.mark.unit
def test_clamped_and_refused_commands_are_counted():
    env = RotaryPendulumEnv('furuta')
    env.reset(seed=0)
    *_, info = env.step(np.array([1e3]))
    assert info['commands_clamped'] == 1 and env.pending == env.voltage_limit
    *_, info = env.step(np.array([np.nan]))
    assert info['commands_rejected'] == 1 and env.pending == 0.0
    with pytest.raises(ValueError, match='needs one value'):
        env.step(np.array([1.0, 2.0]))


def run_random(env, seed, steps=100):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    trace = [obs]
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
        trace.append(obs)
    return np.array(trace)


@pytest.mark.unit
def test_seeded_resets_are_reproducible_and_seeds_differ():
    env = RotaryPendulumEnv('double_serial', task='balance', randomise=0.2, noise_std_rad=1e-3)
    a, b = run_random(env, 7), run_random(env, 7)
    assert np.array_equal(a, b)
    values_7 = env.model_values
    c = run_random(env, 8)
    assert not np.array_equal(a, c)
    assert env.model_values['plant.m2'] != values_7['plant.m2']
    nominal = RotaryPendulumEnv('double_serial', task='balance')
    nominal.reset(seed=7)
    assert nominal.model_values['plant.m2'] == env.cfg.values['plant.m2']
    spread = abs(values_7['plant.m2'] / env.cfg.values['plant.m2'] - 1.0)
    assert 0.0 < spread <= 0.2


@pytest.mark.unit
def test_balance_without_control_falls_and_terminates():
    env = RotaryPendulumEnv('furuta', task='balance')
    env.reset(seed=3)
    total = 0.0
    for _ in range(env.max_steps):
        _, reward, terminated, truncated, info = env.step(np.zeros(1))
        total += reward
        if terminated or truncated:
            break
    assert terminated and not truncated and total < 0.0
    assert not info['is_success'] and info['summary']['balanced'] is False
    wrapped = abs((info['state'][1] + math.pi) % (2 * math.pi) - math.pi)
    assert wrapped > math.radians(env.cfg.values['controller.fall_deg'])


@pytest.mark.unit
def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="task 'hover'"):
        RotaryPendulumEnv('furuta', task='hover')
    with pytest.raises(ValueError, match="rig 'nope'"):  # no shipped config of that name
        RotaryPendulumEnv('nope')
    with pytest.raises(ValueError, match='randomise'):
        RotaryPendulumEnv('furuta', randomise=1.5)
    with pytest.raises(RuntimeError, match='reset'):
        RotaryPendulumEnv('furuta').step(np.zeros(1))


def episode(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return terminated, info


@pytest.mark.slow
def test_package_controller_swings_up_and_balances_the_furuta_as_a_policy():
    env = gym.make('rotpend_ros/Furuta-v0', task='swing_up', episode_seconds=7.0)
    policy = ControllerPolicy(env.unwrapped.cfg)
    terminated, info = episode(env, policy, seed=2)
    assert not terminated and info['is_success'] and policy.mode == 'balance'
    assert info['summary']['time_to_settle_s'] < 4.0


@pytest.mark.slow
@pytest.mark.parametrize('rig', ['double_parallel_strong', 'double_serial'])
def test_package_controller_balances_the_double_rigs_as_a_policy(rig):
    env = RotaryPendulumEnv(rig, task='balance', episode_seconds=4.0, randomise=0.05)
    policy = ControllerPolicy(env.cfg)
    terminated, info = episode(env, policy, seed=1)
    assert not terminated and info['is_success'], info['summary']


@pytest.mark.slow
def test_gym_example_prints_episodes_and_success_rate(capsys):
    code = gym_example.main(['--rig', 'furuta', '--task', 'balance', '--episodes', '2',
                             '--seconds', '3.5'])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert code == 0 and len(lines) == 3
    assert lines[-1] == {'rig': 'furuta', 'task': 'balance', 'via': 'core', 'episodes': 2,
                         'success_rate': 1.0}
    assert all(line['is_success'] and line['final_mode'] == 'balance' for line in lines[:2])
    assert gym_example.main(['--rig', 'nope']) == 2
