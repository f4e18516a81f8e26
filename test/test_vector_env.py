"""The vector environment (rotpend_ros.envs.vector): every step equal to N single environments
stepped alone (states and rewards to 1e-12, the observations exactly), the autoreset, seeding,
gymnasium's checker on each sub-environment."""
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from rotpend_ros.envs import RIGS, RotaryPendulumEnv, RotaryPendulumVectorEnv

pytestmark = pytest.mark.unit

#: rig config name -> gymnasium id
IDS = {rig: env_id for env_id, rig in RIGS.items()}


@pytest.mark.parametrize('rig', ['furuta', 'double_parallel_strong', 'double_serial'])
def test_a_batch_step_equals_single_steps(rig):
    n, kwargs = 3, dict(rig=rig, task='balance', randomise=0.1, noise_std_rad=1e-3,
                        episode_seconds=0.1)
    vector = gym.make_vec(IDS[rig], num_envs=n, vectorization_mode='vector_entry_point',
                          **{k: v for k, v in kwargs.items() if k != 'rig'})
    assert isinstance(vector.unwrapped, RotaryPendulumVectorEnv)
    singles = [RotaryPendulumEnv(**kwargs) for _ in range(n)]
    obs, _ = vector.reset(seed=11)
    assert np.array_equal(obs, np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]))
    rng = np.random.default_rng(2)
    done = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(130):  # 50 samples per episode at 500 Hz: through two autoresets
        actions = rng.uniform(-4.0, 4.0, (n, 1))
        actions[0, 0] = np.nan if rng.random() < 0.05 else actions[0, 0]  # refused as 0 V
        obs, rewards, terminated, truncated, info = vector.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: the first observation, reward 0
                want_obs, want_info = env.reset()
                want_reward, flags = 0.0, (False, False)
                resets += 1
            else:
                want_obs, want_reward, *flags, want_info = env.step(actions[i])
            assert np.array_equal(obs[i], want_obs)
            assert abs(rewards[i] - want_reward) <= 1e-12
            assert np.max(np.abs(info['state'][i] - want_info['state'])) <= 1e-12
            assert (terminated[i], truncated[i]) == tuple(flags)
            assert info['commands_rejected'][i] == want_info['commands_rejected']
        done = terminated | truncated
    assert resets >= n  # every sub-environment went through an autoreset
    vector.close()


@pytest.mark.parametrize('env_id', sorted(RIGS))
def test_gymnasium_check_env_passes_on_each_sub_env(env_id):
    vector = gym.make_vec(env_id, num_envs=2, vectorization_mode='vector_entry_point',
                          task='balance', randomise=0.1)
    for env in vector.unwrapped.envs:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            check_env(env)
        assert [str(w.message) for w in caught if 'normalized' not in str(w.message)] == []
    assert vector.observation_space.shape == (2,) + vector.single_observation_space.shape
    assert vector.action_space.shape == (2, 1)


def test_a_same_step_reset_hands_back_the_last_observation():
    kwargs = dict(rig='furuta', task='balance', episode_seconds=0.02)  # 10 samples
    vector = RotaryPendulumVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    single = RotaryPendulumEnv(**kwargs)
    vector.reset(seed=1)
    single.reset(seed=1)
    for k in range(10):
        obs, _, _, truncated, info = vector.step(np.zeros((2, 1)))
        want, *_ = single.step(np.zeros(1))
    assert truncated.all() and np.array_equal(info['final_obs'][0], want)
    assert np.array_equal(obs[0], single.reset()[0])  # reset at once: the next episode's first


def test_seeds_and_bad_arguments():
    vector = RotaryPendulumVectorEnv(2, rig='furuta', task='balance', randomise=0.1)
    a, _ = vector.reset(seed=[4, 9])
    b, _ = vector.reset(seed=4)
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a[1], b[1])
    with pytest.raises(ValueError, match='3 seeds for 2 environments'):
        vector.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match='num_envs 0'):
        RotaryPendulumVectorEnv(0)
    with pytest.raises(ValueError, match='autoreset_mode'):
        RotaryPendulumVectorEnv(1, autoreset_mode=AutoresetMode.DISABLED)
