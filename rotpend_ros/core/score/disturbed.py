"""The core simulator with a condition's disturbances between the controller and the plant
(see :mod:`rotpend_ros.core.score.conditions`)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.score.conditions import Disturbance
from rotpend_ros.core.sim.simulation import PlantSimulator, Sample


class _DisturbedRig(Rig):
    """A rig with an extra arm torque (N m) held over each sample."""

    extra_torque: float = 0.0

    def torque(self, x: Array, volts: float) -> float:
        return super().torque(x, volts) + self.extra_torque


class DisturbedSimulator(PlantSimulator):
    """:class:`PlantSimulator` with a :class:`Disturbance`'s noise, lag, delay and jitter.

    Encoder noise goes through the configured ``sensing.noise_std_rad`` (set it from
    ``encoder_noise_counts``, see :func:`run_case`); the rest is applied here.  The actuator
    lag is the exact response of a first-order amplifier to the held command, taken at the end
    of each sample and held over the next (a half-sample more lag than the continuous filter;
    hand-written: a one-line recursion per sample).
    """

    def __init__(self, rig: Rig, sensing: Any, dt: float, x0: Array, delay_samples: int,
                 substeps: int, disturbance: Disturbance, seed: int = 0) -> None:
        self.disturbance = disturbance
        self._rng = np.random.default_rng(seed)
        self.amplifier = 0.0
        # The compiled plant (same steps to 1e-12) unless a torque disturbance is added, which
        # the kernels' volts-in step cannot take: then the reference plant with the extra term.
        plant: Rig = (_DisturbedRig(rig.plant, rig.actuator, rig.voltage_limit)
                      if disturbance.torque_noise > 0.0 else FastRig.from_rig(rig))
        super().__init__(plant, sensing, dt, x0,
                         delay_samples + disturbance.extra_delay, substeps)

    def reset(self, x0: Array) -> None:
        super().reset(x0)
        self.amplifier = 0.0
        self.stall_left = 0
        self.burst_left = 0
        self.held_command = 0.0
        if isinstance(self.rig, _DisturbedRig):
            self.rig.extra_torque = 0.0

    def _event_samples(self, every_s: float, max_s: float) -> int:
        """A stall or burst starting at this sample (chance dt / ``every_s``): its length, 2 up
        to ``max_s`` of samples, drawn uniformly; 0 when none starts."""
        if self._rng.random() >= self.dt / every_s:
            return 0
        return int(self._rng.integers(2, max(2, int(round(max_s / self.dt))) + 1))

    def delivered(self) -> bool:
        """Whether the controller gets this sample (False inside a host stall); call once
        per sample."""
        d = self.disturbance
        if d.stall_every_s <= 0.0:
            return True
        if self.stall_left == 0:
            self.stall_left = self._event_samples(d.stall_every_s, d.stall_max_s)
        if self.stall_left > 0:
            self.stall_left -= 1
            return False
        return True

    def sample(self) -> Sample:
        s = super().sample()
        if self.disturbance.velocity_noise > 0.0:
            s.velocity = s.velocity + self._rng.normal(
                0.0, self.disturbance.velocity_noise, s.velocity.shape)
        return s

    def _burst_command(self, volts: float) -> float:
        """The command that reaches the plant: inside a catch-up burst the one it holds."""
        d = self.disturbance
        if d.burst_every_s <= 0.0:
            return volts
        if self.burst_left == 0:
            self.burst_left = self._event_samples(d.burst_every_s, d.burst_max_s)
        if self.burst_left > 1:  # the answer to the burst's last sample gets through
            self.burst_left -= 1
            return self.held_command
        self.burst_left = 0
        self.held_command = volts
        return volts

    def advance(self, volts: float) -> None:
        d = self.disturbance
        volts = self._burst_command(volts)
        self._queue.append(self.rig.clamp(volts) if np.isfinite(volts) else 0.0)
        commanded = self._queue.popleft()
        interval = self.dt
        if d.jitter_s > 0.0:
            interval = float(np.clip(self.dt + self._rng.normal(0.0, d.jitter_s),
                                     0.25 * self.dt, 4.0 * self.dt))
        if d.actuator_lag_s > 0.0:
            self.applied = self.amplifier
            self.amplifier += (1.0 - math.exp(-interval / d.actuator_lag_s)) * (
                commanded - self.amplifier)
        else:
            self.applied = commanded
        if d.torque_noise > 0.0:
            self.rig.extra_torque = float(self._rng.normal(0.0, d.torque_noise))
        self.x = self.rig.step(self.x, self.applied, interval, self.substeps)
        self.steps += 1
        self.t += interval
