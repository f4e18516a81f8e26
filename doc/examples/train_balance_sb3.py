"""Train a balance policy for a rig with stable-baselines3 on the vector environment.

stable-baselines3 is an optional dependency (it brings PyTorch) and not in requirements.txt;
requirements-sb3.txt pins it and says how to install it in .venv-sb3 beside the project's
environment:

    .venv-sb3/bin/python doc/examples/train_balance_sb3.py --rig furuta --envs 8 --steps 200000
    .venv-sb3/bin/python -m rotpend_ros.tools.score --policy out/balance_sac.zip \
        --start balance --controller configured

The N sub-environments of ``rotpend_ros.envs.RotaryPendulumVectorEnv`` (plants stepped by one
compiled call; the same dynamics as N single environments) are handed to SAC through a small
adapter to stable-baselines3's own VecEnv interface (SB3 does not take a gymnasium.vector
environment).  The task is ``balance`` with a 10 % model draw at every reset; at the end the
policy runs ``--eval`` episodes on a single environment and the success rate (every pendulum
within 2 deg of the target for the last 2 s) is printed; the policy is saved to ``--out``
(``.zip``), which ``score --policy`` scores like any controller from a balance start.
"""
from __future__ import annotations

import argparse
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecEnv

from rotpend_ros.envs import RotaryPendulumEnv, RotaryPendulumVectorEnv


class SB3VectorEnv(VecEnv):
    """stable-baselines3's VecEnv over a RotaryPendulumVectorEnv in same-step autoreset."""

    def __init__(self, vector: RotaryPendulumVectorEnv) -> None:
        self.vector = vector
        self._actions = np.zeros((vector.num_envs, 1))
        super().__init__(vector.num_envs, vector.single_observation_space,
                         vector.single_action_space)

    def reset(self) -> np.ndarray:
        seeds = getattr(self, '_seeds', [None] * self.num_envs)
        obs, _ = self.vector.reset(seed=None if all(s is None for s in seeds) else seeds)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs, 1)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, infos = self.vector.step(self._actions)
        dones = terminated | truncated
        out = []
        for i in range(self.num_envs):
            info: dict[str, Any] = {'TimeLimit.truncated': bool(truncated[i]
                                                                and not terminated[i])}
            if dones[i]:  # SB3's convention: the last observation of the finished episode
                info['terminal_observation'] = infos['final_obs'][i]
                info['is_success'] = bool(infos['final_info']['is_success'][i])
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.vector.close()

    def _envs(self, indices: Any) -> list[RotaryPendulumEnv]:
        return [self.vector.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for env in self._envs(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None,
                   **kwargs: Any) -> list[Any]:
        return [getattr(env, method_name)(*args, **kwargs) for env in self._envs(indices)]

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._envs(indices)]


def evaluate(model: SAC, rig: str, episodes: int, seed: int) -> float:
    """Success rate of the deterministic policy on single balance episodes."""
    env = RotaryPendulumEnv(rig, task='balance', randomise=0.1)
    wins = 0
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        wins += bool(info['is_success'])
    return wins / episodes


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rig', default='furuta')
    ap.add_argument('--envs', type=int, default=8, help='sub-environments')
    ap.add_argument('--steps', type=int, default=200_000, help='environment steps in total')
    ap.add_argument('--eval', type=int, default=20, help='evaluation episodes')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', default='out/balance_sac')
    a = ap.parse_args(argv)
    vector = RotaryPendulumVectorEnv(a.envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                     rig=a.rig, task='balance', randomise=0.1)
    env = SB3VectorEnv(vector)
    env.seed(a.seed)
    model = SAC('MlpPolicy', env, seed=a.seed, verbose=1, gamma=0.995)
    model.learn(total_timesteps=a.steps)
    model.save(a.out)
    rate = evaluate(model, a.rig, a.eval, a.seed + 10_000)
    print(f'{a.rig} balance, {a.steps} steps on {a.envs} environments: success '
          f'{100 * rate:.0f} % of {a.eval} episodes; policy saved to {a.out}.zip')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
