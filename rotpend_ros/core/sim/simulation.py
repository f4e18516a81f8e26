"""The simulator's core: true plant state, command delay line, encoder sensing.

simulator_node wraps :class:`PlantSimulator` (through core/sim/lockstep.py);
core/studies/closed_loop.py couples it to a controller in-process for tests, Monte-Carlo
studies and paper reproductions.  It takes plain parameters: ``RigConfig.plant_simulator``
builds the configured one.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from rotpend_ros.core.measure.encoder import rest_positions
from rotpend_ros.core.plants.base import Array, solve_small
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.measure.sensing import JointEstimator, SensingParams


@dataclass
class Sample:
    """One published measurement: what joint_states carries."""

    t: float
    position: Array
    velocity: Array
    effort: Array


class PlantSimulator:
    """Fixed-rate plant simulation with sensing as a rig delivers it.

    Each :meth:`advance` call takes the command computed from the latest sample; with
    ``delay_samples = 1`` that command is applied over the *next* interval (the timing of a
    driver that writes each set-point at the following sample instant).
    """

    def __init__(self, rig: Rig, sensing: SensingParams, dt: float, x0: Array,
                 delay_samples: int = 1, substeps: int = 4) -> None:
        self.rig = rig
        self.sensing_params = sensing
        self.dt = dt
        self.delay_samples = delay_samples
        self.substeps = substeps
        self.commands_rejected = 0
        self.commands_clamped = 0
        self.reset(x0)

    def reset(self, x0: Array) -> None:
        """Back to ``x0`` at t = 0 with zero commands queued."""
        n = self.rig.n_dof
        self.x = np.array(x0, dtype=float)
        self.t = 0.0
        self.steps = 0
        self.applied = 0.0
        self._queue: deque[float] = deque([0.0] * self.delay_samples)
        # The encoders are zeroed at start-up: arm at 0, pendulums hanging at pi.
        self.estimator = JointEstimator(n, self.sensing_params, rest_positions(n))
        self.estimator.velocity.reset(self.estimator.measure(self.x[:n]), self.t, self.x[n:])

    def accept(self, volts: float) -> float:
        """Validate a received command: NaN/inf refused (0 V, counted), others clamped."""
        if not math.isfinite(volts):
            self.commands_rejected += 1
            return 0.0
        clamped = self.rig.clamp(volts)
        if clamped != volts:
            self.commands_clamped += 1
        return clamped

    def sample(self) -> Sample:
        """Measurement at the current time."""
        n = self.rig.n_dof
        position, velocity = self.estimator.sample(self.x[:n], self.t)
        effort = np.zeros(n)
        effort[0] = self.rig.torque(self.x, self.applied)
        return Sample(self.t, position, velocity, effort)

    def impulse(self, n_m_s: float, joint: int = 1) -> None:
        """A torque impulse of ``n_m_s`` (N m s) on ``joint`` (default the first pendulum),
        short against a sample (a tap): the rates jump by M(q)^-1 times it, the plant's own
        mass matrix; the angles do not move."""
        n = self.rig.n_dof
        if not 0 <= joint < n or not math.isfinite(n_m_s):
            raise ValueError(f'impulse needs a joint in 0..{n - 1} and a finite N m s, got '
                             f'joint {joint}, {n_m_s}')
        generalised = np.zeros(n)
        generalised[joint] = n_m_s
        self.x[n:] += solve_small(self.rig.plant.mass_matrix(self.x[:n]), generalised)

    def advance(self, volts: float) -> None:
        """Queue the (accepted) command for the latest sample and integrate one sample."""
        applied = self.command(volts)
        self.arrive(self.rig.step(self.x, applied, self.dt, self.substeps))

    def command(self, volts: float) -> float:
        """The first half of :meth:`advance`: queue ``volts`` (clamped, NaN/inf as 0 V) and
        return the command applied over the coming sample, V (for a caller that integrates
        many simulators at once)."""
        self._queue.append(self.rig.clamp(volts) if np.isfinite(volts) else 0.0)
        self.applied = self._queue.popleft()
        return self.applied

    def arrive(self, x: Array) -> None:
        """The second half of :meth:`advance`: the plant reached ``x`` one sample on with the
        command of :meth:`command` held."""
        self.x = np.asarray(x, dtype=float)
        self.steps += 1
        self.t = self.steps * self.dt
