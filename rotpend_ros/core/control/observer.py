"""Steady-state Kalman filter for balance: velocities from quantised angles without the noise.

A 2048-count encoder sampled at 1 kHz makes a differenced velocity jump by 3 rad/s per count;
through an LQR velocity gain of ~10 V s/rad that is volts of chatter.  Near the balance point
the plant is linear and its input is known, so the optimal estimator is a Kalman filter on the
design model (the dual Riccati equation, as python-control's dlqe), which knows the
one-sample command delay as well.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from rotpend_ros.core.control.lqr import dlqe_gain, LqrDesign
from rotpend_ros.core.plants.base import Array


class BalanceObserver:
    """Predictor-corrector Kalman filter on the ZOH model of an :class:`LqrDesign`.

    Parameters
    ----------
    design : LqrDesign
        Supplies the discrete model (a_d, b_d) at the sample period.
    angle_step : float
        Encoder resolution, rad; the measurement noise is its quantisation variance step^2/12.
    input_noise : float
        Standard deviation of unmodelled input disturbance, V (friction, model error): the
        filter's trust in the model.
    delay_samples : int
        Samples between a command and its application (as the design assumed).
    """

    def __init__(self, design: LqrDesign, angle_step: float, input_noise: float = 0.5,
                 delay_samples: int = 1) -> None:
        a, b = design.a_d, design.b_d
        n2 = a.shape[0]
        self.n = n2 // 2
        self.a, self.b = a, b
        self.c = np.hstack([np.eye(self.n), np.zeros((self.n, self.n))])
        # Disturbance enters with the input, plus a little on every state for model error.
        g = np.hstack([b, np.eye(n2)])
        qn = np.diag([input_noise ** 2] + [1e-10] * self.n + [1e-6] * self.n)
        rn = np.eye(self.n) * angle_step ** 2 / 12.0
        self.gain = dlqe_gain(a, g, self.c, qn, rn)
        self.delay_samples = delay_samples
        self.x_pred = np.zeros(n2)
        self._inputs: deque[float] = deque([0.0] * (delay_samples + 1),
                                           maxlen=delay_samples + 1)

    def reset(self, x: Array, command_in_force: float = 0.0) -> None:
        """Start from a measured state (error coordinates) and the command being applied."""
        self.x_pred = np.array(x, dtype=float)
        self._inputs.extend([command_in_force] * (self.delay_samples + 1))

    def take_state(self, other: 'BalanceObserver') -> None:
        """Continue from ``other``'s estimate and queued commands (a retuned filter)."""
        self.x_pred = other.x_pred.copy()
        self._inputs.extend(list(other._inputs)[-(self.delay_samples + 1):])

    def correct(self, positions: Array) -> Array:
        """Estimate of this sample's state from its measured positions (rad)."""
        return self.x_pred + self.gain @ (np.asarray(positions) - self.c @ self.x_pred)

    def predict(self, estimate: Array, command: float) -> None:
        """Advance to the next sample; ``command`` (V) is the one computed this sample.

        The plant applies commands ``delay_samples`` late, so the prediction uses the command
        that is actually in force over the coming interval.
        """
        self._inputs.append(command)
        self.x_pred = self.a @ estimate + self.b[:, 0] * self._inputs[0]

    def coast(self, samples: int) -> None:
        """Advance over ``samples`` samples the controller never saw (a host stall): the plant
        held the last command sent, so that command is in force over each of them."""
        for _ in range(samples):
            self._inputs.append(self._inputs[-1])
            self.x_pred = self.a @ self.x_pred + self.b[:, 0] * self._inputs[0]
