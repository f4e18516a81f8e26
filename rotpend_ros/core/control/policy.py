"""A learned policy as a controller: the gym environments' observation of a measured state,
a linear policy saved to a file, and the controller interface the studies run.

The observation (float32), n joints in joint_states order, is what
:class:`rotpend_ros.envs.RotaryPendulumEnv` hands a policy::

    [sin q_0 .. sin q_n-1, cos q_0 .. cos q_n-1, qd_0 .. qd_n-1, u_applying / V_max]

so a policy trained on the environments runs on the studies' closed loop (``score``) exactly
as it ran in training.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.plants.base import Array

#: bound of the rate observations, rad/s
RATE_LIMIT = 100.0
#: what a policy was trained for: a swing-up from hanging, or balance near upright only
POLICY_TASKS = ('swing_up', 'balance')


class PolicyError(ValueError):
    """A policy file that cannot be read (the message names the file and the field)."""


def observation(position: Array, velocity: Array, pending: float, voltage_limit: float
                ) -> np.ndarray:
    """The environments' observation of a measured state.

    Parameters
    ----------
    position : (n,) array
        Joint angles as published, rad.
    velocity : (n,) array
        Joint rates as published, rad/s (clipped to +-:data:`RATE_LIMIT`).
    pending : float
        The command applied over the coming interval, V (0 without a command delay).
    voltage_limit : float
        The amplifier's limit, V (the last entry is ``pending / voltage_limit``).

    Returns
    -------
    (3 n + 1,) float32 array
    """
    return np.concatenate([np.sin(position), np.cos(position),
                           np.clip(velocity, -RATE_LIMIT, RATE_LIMIT),
                           [pending / voltage_limit]]).astype(np.float32)


@dataclass(frozen=True)
class LinearPolicy:
    """``action = weights @ observation + bias`` (V): the smallest policy a file holds.

    Attributes
    ----------
    weights : (3 n + 1,) array
        Volts per observation entry.
    bias : float
        V.
    task : str
        What it was made for (:data:`POLICY_TASKS`): ``balance`` policies are scored from a
        start near upright only.
    """

    weights: np.ndarray
    bias: float = 0.0
    task: str = 'balance'

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.array([float(self.weights @ np.asarray(obs, dtype=float)) + self.bias])

    def save(self, path: str | Path) -> None:
        """Write the policy as a numpy ``.npz`` file (weights, bias, task)."""
        np.savez(path, weights=np.asarray(self.weights, dtype=float), bias=self.bias,
                 task=self.task)

    @classmethod
    def load(cls, path: str | Path) -> 'LinearPolicy':
        """Read a policy :meth:`save` wrote.

        Raises
        ------
        PolicyError
            The file cannot be read, or a field is missing or invalid (named).
        """
        try:
            with np.load(path, allow_pickle=False) as f:
                fields = {k: f[k] for k in f.files}
        except (OSError, ValueError) as err:
            raise PolicyError(f'policy {path}: not a readable .npz file ({err})') from None
        if 'weights' not in fields:
            raise PolicyError(f"policy {path}: no field 'weights' (fields: "
                              f"{', '.join(sorted(fields)) or 'none'})")
        weights = np.asarray(fields['weights'], dtype=float).reshape(-1)
        bias = float(fields.get('bias', 0.0))
        task = str(fields.get('task', 'balance'))
        if not (np.all(np.isfinite(weights)) and math.isfinite(bias)):
            raise PolicyError(f"policy {path}: 'weights' and 'bias' must be finite")
        if task not in POLICY_TASKS:
            raise PolicyError(f"policy {path}: 'task' is {task!r}, not one of "
                              f"{', '.join(POLICY_TASKS)}")
        return cls(weights, bias, task)


class PolicyController:
    """A policy (observation -> action in V) with the controller interface of the studies'
    closed loop (:func:`rotpend_ros.core.studies.closed_loop.run_closed_loop`).

    A policy has no modes: it reports :attr:`Mode.BALANCE` throughout (the figures 'in
    balance' cover the whole run).  Its observation's last entry is its own previous command
    clamped to the amplifier's limit, as the environment's with a command delay.

    Parameters
    ----------
    policy : callable
        ``policy(observation) -> action``; the action's single entry is the arm command, V.
    n_dof : int
        Joints (the state has ``2 n_dof`` entries).
    voltage_limit : float
        The amplifier's limit, V.
    delayed : bool
        The rig delays commands by a sample or more (the observation then carries the
        pending command; else 0).
    """

    mode = Mode.BALANCE

    def __init__(self, policy: Callable[[np.ndarray], Any], n_dof: int, voltage_limit: float,
                 delayed: bool) -> None:
        self.policy = policy
        self.n = n_dof
        self.voltage_limit = voltage_limit
        self.delayed = delayed
        self.pending = 0.0

    def enable(self, on: bool) -> None:
        """Start (or stop) an episode: no command pending."""
        self.pending = 0.0

    def missed(self, samples: int) -> None:
        """Samples a stall kept from the policy: nothing to do (it keeps no state)."""

    def update(self, x: Array, dt: float) -> float:
        """The command for measured state ``x`` (positions, rates), V; NaN is passed on (the
        plant refuses and counts it)."""
        n = self.n
        obs = observation(x[:n], x[n:2 * n], self.pending if self.delayed else 0.0,
                          self.voltage_limit)
        volts = float(np.asarray(self.policy(obs), dtype=float).reshape(-1)[0])
        self.pending = (float(np.clip(volts, -self.voltage_limit, self.voltage_limit))
                        if math.isfinite(volts) else 0.0)
        return volts
