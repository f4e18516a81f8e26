"""A gymnasium environment per rig on the core simulation (no ROS in the loop).

The environment is the simulator_node's core, :class:`~rotpend_ros.core.sim.simulation.
PlantSimulator`, with the rig config's timing and sensing: one step is one sample period,
angles are quantised encoder counts, rates the filtered-difference estimates, and an action
takes effect one sample later (``timing.command_delay_samples``), as on the topics.

Observation (float32), n joints in joint_states order::

    [sin q_0 .. sin q_n-1, cos q_0 .. cos q_n-1, qd_0 .. qd_n-1, u_applying / V_max]

The last entry is the command being applied over the coming interval (the one sent at the
previous step): with a one-sample delay it is part of the plant's state, as in the package's
delay-augmented LQR.  Rates are clipped to +-``RATE_LIMIT``.  Action: arm command in volts,
shape (1,), within +-``actuator.voltage_limit`` (larger commands are clamped and NaN/inf
refused as 0 V, as the nodes do; both counted in ``info``).

Tasks: ``swing_up`` starts hanging at rest (plus ``init_noise``); ``balance`` starts within
``balance_init_deg`` of the target and terminates when a pendulum is farther than
``controller.fall_deg`` from it.  Both terminate beyond ``controller.arm_hard_limit``.  Reward
per step: -(e' Q e + R u^2) dt with the config's LQR weights (``controller.q_weights``,
``controller.r_weight``), e the error from the target with wrapped pendulum angles.
``info['is_success']``: the project's benchmark criterion (core/studies/metrics.py): every pendulum
within ``tolerance_deg`` (2 deg) of the target for the last ``success_hold_s`` seconds; at the
episode's end ``info['summary']`` is the run's BalanceSummary.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium import spaces

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.policy import observation, RATE_LIMIT
from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.studies.montecarlo import perturbed_values
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.ros.paths import config_file

TASKS = ('swing_up', 'balance')


def load_config(rig: str | Path | RigConfig) -> RigConfig:
    """A RigConfig from a config object, a params file path, or a shipped rig's name."""
    if isinstance(rig, RigConfig):
        return rig
    path = Path(rig)
    if path.suffix not in ('.yaml', '.yml'):
        try:
            path = config_file(f'{rig}.yaml')
        except OSError:  # neither a source checkout nor an ament install (no share to look in)
            raise ValueError(f'rig {str(rig)!r}: no config/{rig}.yaml found') from None
    if not path.is_file():
        raise ValueError(f'rig {str(rig)!r}: no params file {path}')
    try:
        return RigConfig.from_file(path)
    except (OSError, yaml.YAMLError) as err:  # ConfigError is a ValueError already
        raise ValueError(f'rig {str(rig)!r}: {err}') from None


class RotaryPendulumEnv(gym.Env):
    """Swing-up or balance of one configured rig; see the module docstring.

    Parameters
    ----------
    rig : str, path or RigConfig
        ``'furuta'``, ``'double_parallel'``, ``'double_parallel_strong'``,
        ``'double_serial'`` (config/<rig>.yaml), a params file, or a config.
    task : {'swing_up', 'balance'}
    episode_seconds : float, optional
        Truncation time, s (default 10 for swing_up, 5 for balance).
    randomise : float
        Each plant and actuator parameter scaled by U(1 - r, 1 + r) at every reset (the
        Monte-Carlo study's draw, core/studies/montecarlo.py); 0 keeps the nominal model.
    noise_std_rad : float, optional
        Encoder angle noise before quantisation, rad (default: the config's).
    init_noise : float
        Uniform spread of the initial angles (rad) and rates (rad/s) around the start.
    balance_init_deg : float
        balance: largest initial pendulum offset from the target, deg.
    success_hold_s : float, optional
        Time within tolerance that counts as success, s (default 3 s swing_up, 2 s balance).
    tolerance_deg : float
        Success tolerance on every pendulum, deg.
    """

    metadata = {'render_modes': []}

    def __init__(self, rig: str | Path | RigConfig = 'furuta', task: str = 'swing_up',
                 episode_seconds: float | None = None, randomise: float = 0.0,
                 noise_std_rad: float | None = None, init_noise: float = 0.01,
                 balance_init_deg: float = 5.0, success_hold_s: float | None = None,
                 tolerance_deg: float = 2.0, render_mode: str | None = None) -> None:
        if task not in TASKS:
            raise ValueError(f'task {task!r}: not one of {", ".join(TASKS)}')
        if not 0.0 <= randomise < 1.0:
            raise ValueError(f'randomise {randomise!r}: needs 0 <= randomise < 1')
        if render_mode is not None:
            raise ValueError(f'render_mode {render_mode!r}: this environment does not render')
        for name, value in (('init_noise', init_noise), ('balance_init_deg', balance_init_deg),
                            ('tolerance_deg', tolerance_deg)):
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} {value!r}: needs a finite value >= 0')
        self.cfg = load_config(rig)
        self.task = task
        self.randomise = randomise
        self.noise_std_rad = noise_std_rad
        self.init_noise = init_noise
        self.balance_init = math.radians(balance_init_deg)
        self.tolerance_deg = tolerance_deg
        self.dt = self.cfg.dt
        default_seconds = 10.0 if task == 'swing_up' else 5.0
        self.episode_seconds = float(episode_seconds or default_seconds)
        self.success_hold_s = float(success_hold_s if success_hold_s is not None
                                    else (3.0 if task == 'swing_up' else 2.0))
        self.max_steps = int(round(self.episode_seconds / self.dt))
        self.metadata = dict(self.metadata, render_fps=self.cfg.values['timing.sample_rate_hz'])
        self.render_mode = None
        self.n = self.cfg.n_dof
        self.target = np.concatenate([[0.0], self.cfg.target()])
        self.voltage_limit = float(self.cfg.values['actuator.voltage_limit'])
        self.q_weights = self.cfg.q_weights()
        self.r_weight = float(self.cfg.values['controller.r_weight'])
        self.fall = math.radians(self.cfg.values['controller.fall_deg'])
        self.arm_limit = float(self.cfg.values['controller.arm_hard_limit'])
        n = self.n
        high = np.concatenate([np.ones(2 * n), np.full(n, RATE_LIMIT), [1.0]]).astype(np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        v = np.float32(self.voltage_limit)
        self.action_space = spaces.Box(-v, v, shape=(1,), dtype=np.float32)
        self.sim: PlantSimulator | None = None

    # --- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episode; ``seed`` makes it (model draw, start, noise) reproducible."""
        super().reset(seed=seed)
        rng = self.np_random
        plant_cfg = self.cfg
        if self.randomise > 0.0:
            factors = perturbed_values(self.cfg, rng, self.randomise)
            plant_cfg = self.cfg.with_values(**{
                k.replace('.', '__'): self.cfg.values[k] * f for k, f in factors.items()
                if isinstance(self.cfg.values[k], float)})
        sensing = dataclasses.replace(
            self.cfg.sensing(), seed=int(rng.integers(0, 2 ** 31)),
            noise_std_rad=(self.cfg.sensing().noise_std_rad if self.noise_std_rad is None
                           else float(self.noise_std_rad)))
        n = self.n
        if self.task == 'swing_up':
            x0 = self.cfg.initial_state()
        else:
            x0 = np.concatenate([self.target, np.zeros(n)])
            x0[1:n] += rng.uniform(-self.balance_init, self.balance_init, n - 1)
        x0 = x0 + rng.uniform(-self.init_noise, self.init_noise, 2 * n)
        timing = self.cfg.timing()
        self.model_values = dict(plant_cfg.values)
        self.sim = PlantSimulator(plant_cfg.rig(), sensing, self.dt, x0,
                                  timing.command_delay_samples, timing.substeps)
        self._begin()
        self._record(self.sim.t, self.sim.x)
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Send ``action`` (V), advance one sample, observe."""
        if self.sim is None:
            raise RuntimeError('call reset() before step()')
        sim = self.sim
        self.pending = sim.accept(self._volts(action))  # clamped, or 0 V for NaN/inf
        sim.advance(self.pending)
        reward, terminated, truncated = self._score(sim.t, sim.x)
        info = self._info()
        if terminated or truncated:
            info['summary'] = self._summary()
        return self._observation(), reward, terminated, truncated, info

    # --- shared with the topic variant (envs/topic.py) --------------------------------------
    def _begin(self) -> None:
        """Episode counters."""
        self.steps = 0
        self.pending = 0.0
        self.held_s = 0.0
        self._t: list[float] = []
        self._q: list[np.ndarray] = []

    @staticmethod
    def _volts(action: Any) -> float:
        volts = np.asarray(action, dtype=float).reshape(-1)
        if volts.size != 1:
            raise ValueError(f'action {action!r}: needs one value (arm command, V)')
        return float(volts[0])

    def _score(self, t: float, x: np.ndarray) -> tuple[float, bool, bool]:
        """Reward, terminated, truncated after a step that reached state ``x`` at ``t``."""
        self.steps += 1
        self._record(t, x)
        n = self.n
        error = self._error(x)
        cost = float(error @ (self.q_weights * error) + self.r_weight * self.pending ** 2)
        worst = float(np.max(np.abs(error[1:n])))
        self.held_s = self.held_s + self.dt if math.degrees(worst) <= self.tolerance_deg else 0.0
        terminated = bool(abs(x[0]) > self.arm_limit
                          or (self.task == 'balance' and worst > self.fall)
                          or not np.all(np.isfinite(x)))
        return -cost * self.dt, terminated, self.steps >= self.max_steps

    def _summary(self) -> dict[str, Any]:
        return summarise(np.asarray(self._t), np.asarray(self._q), np.full(len(self._t), ''),
                         self.target[1:], self.tolerance_deg, self.success_hold_s).as_dict()

    def _error(self, x: np.ndarray) -> np.ndarray:
        error = x - np.concatenate([self.target, np.zeros(self.n)])
        error[1:self.n] = wrap_angle(error[1:self.n])
        return error

    def _record(self, t: float, x: np.ndarray) -> None:
        self._t.append(t)
        self._q.append(np.array(x[:self.n], dtype=float))

    def _encode(self, position: np.ndarray, velocity: np.ndarray, delayed: bool
                ) -> np.ndarray:
        # With a one-sample delay the last action is applied over the coming interval.
        return observation(position, velocity, self.pending if delayed else 0.0,
                           self.voltage_limit)

    def _observation(self) -> np.ndarray:
        s = self.sim.sample()
        return self._encode(s.position, s.velocity, self.sim.delay_samples > 0)

    def _info(self) -> dict[str, Any]:
        return {'t': self.sim.t, 'state': self.sim.x.copy(), 'held_s': self.held_s,
                'is_success': self.held_s >= self.success_hold_s - 1e-9,
                'commands_clamped': self.sim.commands_clamped,
                'commands_rejected': self.sim.commands_rejected}
