"""The package's own swing-up and balance controller as a policy on the environment's
observations (core/control/supervisor.py, designed on the nominal model of the config)."""
from __future__ import annotations

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.wrapping import wrap_float


class ControllerPolicy:
    """obs -> action with the configured SwitchingController.

    The controller wants the joint angles as published (the arm continuous, for its soft and
    hard limits); the observation has sin and cos, so the policy unwraps the arm angle sample by
    sample (it turns less than pi per sample at any rate the rigs reach).  Pendulum angles are
    wrapped by the controller anyway.
    """

    def __init__(self, cfg: RigConfig) -> None:
        self.cfg = cfg
        self.n = cfg.n_dof
        self.dt = cfg.dt
        self.controller = cfg.controller_core()
        self.reset()

    def reset(self) -> None:
        """Start of an episode: enable the controller (swing-up, then balance)."""
        self.controller.enable(True)
        self.arm: float | None = None

    @property
    def mode(self) -> str:
        """The controller's mode (idle, swing_up, balance, fault)."""
        return self.controller.mode.value

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        n = self.n
        obs = np.asarray(observation, dtype=float)
        angles = np.arctan2(obs[:n], obs[n:2 * n])
        if self.arm is None:
            self.arm = float(angles[0])
        else:
            step = wrap_float(float(angles[0]) - self.arm)
            self.arm += step
        angles[0] = self.arm
        x = np.concatenate([angles, obs[2 * n:3 * n]])
        return np.array([self.controller.update(x, self.dt)], dtype=np.float32)
