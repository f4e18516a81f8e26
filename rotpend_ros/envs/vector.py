"""A ``gymnasium.vector`` environment of N copies of one rig, the plants stepped together.

:class:`RotaryPendulumVectorEnv` holds N :class:`~rotpend_ros.envs.rotary.RotaryPendulumEnv`
(each with its own seed, model draw, start and encoder noise, as N single environments) and
advances all N plants by one compiled call per step
(:func:`rotpend_ros.core.compiled.kernels.integrate_batch`, the kernels that equal the reference
plants to 1e-12); everything else of a step (command checks, delay line, sensing, reward,
termination) is the single environment's own code.  Sub-environment ``i`` of
``reset(seed=s)`` is the single environment reset with seed ``s + i``.  A sub-environment that
terminates or truncates is reset on the next step (gymnasium's next-step autoreset, the
default): that step returns its first observation, reward 0 and neither flag; with
``autoreset_mode=AutoresetMode.SAME_STEP`` it is reset at once, its last observation and info in
``info['final_obs']`` and ``info['final_info']`` (the form stable-baselines3 expects).

    import gymnasium as gym
    import rotpend_ros.envs
    envs = gym.make_vec('rotpend_ros/Furuta-v0', num_envs=8, task='balance',
                        vectorization_mode='vector_entry_point')
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.rig import pack, plant_kind
from rotpend_ros.envs.rotary import RotaryPendulumEnv


class RotaryPendulumVectorEnv(VectorEnv):
    """N environments of one rig; keyword arguments are :class:`RotaryPendulumEnv`'s.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments (at least 1).
    autoreset_mode : AutoresetMode
        ``NEXT_STEP`` (default) or ``SAME_STEP``.
    **kwargs
        ``rig``, ``task``, ``randomise`` ... for every sub-environment.
    """

    metadata = {'render_modes': [], 'autoreset_mode': AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **kwargs: Any) -> None:
        if int(num_envs) < 1:
            raise ValueError(f'num_envs {num_envs!r}: needs at least 1')
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f'autoreset_mode {autoreset_mode!r}: next_step or same_step')
        self.num_envs = int(num_envs)
        self._spec: EnvSpec | None = None
        self.envs = [RotaryPendulumEnv(**kwargs) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.kind = plant_kind(first.cfg.rig())
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=first.metadata['render_fps'],
                             autoreset_mode=self.autoreset_mode)
        self.render_mode = None
        self.params = np.zeros((self.num_envs, kernels.N_PARAMS))
        self.states = np.zeros((self.num_envs, 2 * first.n))
        self.volts = np.zeros(self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    @property
    def spec(self) -> EnvSpec | None:  # type: ignore[override]
        """The spec ``gymnasium.make_vec`` gave; each sub-environment gets its single form."""
        return self._spec

    @spec.setter
    def spec(self, spec: EnvSpec | None) -> None:
        self._spec = spec
        if spec is not None:
            single = {k: v for k, v in spec.kwargs.items()
                      if k not in ('num_envs', 'vectorization_mode')}
            for env in self.envs:
                env.spec = dataclasses.replace(spec, kwargs=single)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Every sub-environment anew; an int ``seed`` seeds sub-environment i with seed + i."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f'{len(seeds)} seeds for {self.num_envs} environments')
        observations, infos = [], {}
        for i, s in enumerate(seeds):
            obs, info = self._reset_one(i, s, options)
            observations.append(obs)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return np.stack(observations), infos

    def _reset_one(self, i: int, seed: int | None, options: dict[str, Any] | None
                   ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset sub-environment ``i``; its (possibly redrawn) plant packed for the kernels."""
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self.params[i] = pack(self.envs[i].sim.rig)
        return obs, info

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """One sample of every sub-environment (``actions``: (N, 1) volts)."""
        actions = np.asarray(actions, dtype=float).reshape(self.num_envs, -1)
        stepping = np.flatnonzero(~self._autoreset)
        for i in stepping:
            env = self.envs[i]
            if env.sim is None:
                raise RuntimeError('call reset() before step()')
            env.pending = env.sim.accept(env._volts(actions[i]))  # clamped, or 0 V for NaN/inf
            self.volts[i] = env.sim.command(env.pending)
            self.states[i] = env.sim.x
        step = self.envs[0].sim
        rows = self.states[stepping]
        kernels.integrate_batch(self.kind, self.params[stepping], rows, self.volts[stepping],
                                step.dt, step.substeps)
        observations = np.empty((self.num_envs,) + self.single_observation_space.shape,
                                dtype=self.single_observation_space.dtype)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for row, i in enumerate(stepping):
            env = self.envs[i]
            env.sim.arrive(rows[row].copy())
            rewards[i], terminated[i], truncated[i] = env._score(env.sim.t, env.sim.x)
            info = env._info()
            if terminated[i] or truncated[i]:
                info['summary'] = env._summary()
            observations[i] = env._observation()
            if self.autoreset_mode == AutoresetMode.SAME_STEP and (terminated[i] or truncated[i]):
                final = {'final_obs': observations[i].copy(), 'final_info': info}
                observations[i], info = self._reset_one(i, None, None)
                info = {**info, **final}
            infos = self._add_info(infos, info, i)
        for i in np.flatnonzero(self._autoreset):
            observations[i], info = self._reset_one(i, None, None)
            infos = self._add_info(infos, info, i)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = terminated | truncated
        return observations, rewards, terminated, truncated, infos
