"""Closed-loop simulation of many draws at once: every plant of a study stepped together.

:class:`BatchSimulation` is :class:`~rotpend_ros.core.sim.simulation.PlantSimulator` and
:func:`~rotpend_ros.core.studies.closed_loop.run_closed_loop` for N rigs of one plant type: the
plant states are one (N, 2n) array advanced by one compiled call per sample
(:func:`rotpend_ros.core.compiled.kernels.integrate_batch`), the encoder model and the velocity
estimator run as array operations over all draws, and each draw keeps its own controller.  The
arithmetic per draw is exactly that of a PlantSimulator on a :class:`FastRig`, so the traces are
equal draw by draw (test/test_fast.py).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from rotpend_ros.core.control.supervisor import Mode, SwitchingController
from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.rig import FastRig, pack, plant_kind
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.measure.sensing import SensingParams, quantise


class BatchSimulation:
    """N plants of one type with the PlantSimulator's sensing and command timing.

    Parameters
    ----------
    rigs : sequence of Rig
        One rig per draw (reference or fast: the kernels are packed from them), same plant type.
    sensing : SensingParams
        Encoder and velocity estimator settings (shared; each draw has its own noise stream).
    dt : float
        Sample period, s.
    x0 : (2n,) or (N, 2n) array
        Initial true states.
    delay_samples, substeps : int
        As for PlantSimulator.
    """

    def __init__(self, rigs: Sequence[Rig], sensing: SensingParams, dt: float, x0: Array,
                 delay_samples: int = 1, substeps: int = 4) -> None:
        if not rigs:
            raise ValueError('BatchSimulation needs at least one rig')
        kinds = {plant_kind(r) for r in rigs}
        if len(kinds) != 1:
            raise ValueError('BatchSimulation needs rigs of one plant type')
        self.kind = kinds.pop()
        self.rigs = list(rigs)
        self.n = rigs[0].n_dof
        self.params = np.array([r.packed if isinstance(r, FastRig) else pack(r) for r in rigs])
        self.limits = self.params[:, 0].copy()
        self.sensing = sensing
        self.dt = dt
        self.delay_samples = delay_samples
        self.substeps = substeps
        self.reset(x0)

    def reset(self, x0: Array) -> None:
        """All draws back to ``x0`` at t = 0 with zero commands queued."""
        count, n = len(self.rigs), self.n
        self.x = np.array(np.broadcast_to(np.asarray(x0, dtype=float), (count, 2 * n)))
        self.t = 0.0
        self.steps = 0
        self.applied = np.zeros(count)
        self._queue: deque[Array] = deque(np.zeros(count) for _ in range(self.delay_samples))
        self.reference = np.concatenate([[0.0], np.full(n - 1, math.pi)])
        # One noise stream per draw, seeded as each PlantSimulator's JointEstimator is.
        self._rngs = [np.random.default_rng(self.sensing.seed) for _ in range(count)]
        self._last = self._measure()
        self._last_t = self.t
        self.velocity = self.x[:, n:].copy()

    def _measure(self) -> Array:
        angles = self.x[:, :self.n]
        if self.sensing.noise_std_rad > 0.0:
            noise = np.array([rng.normal(0.0, self.sensing.noise_std_rad, self.n)
                              for rng in self._rngs])
            angles = angles + noise
        return quantise(angles, self.sensing.counts_per_rev, self.reference)

    def sample(self) -> tuple[Array, Array]:
        """Measured angles (rad) and estimated velocities (rad/s) of every draw, (N, n) each."""
        position = self._measure()
        if self.t > self._last_t:  # VelocityEstimator.update, one row per draw
            step = self.t - self._last_t
            a = math.exp(-2.0 * math.pi * self.sensing.velocity_cutoff_hz * step)
            raw = (position - self._last) / step
            self.velocity = a * self.velocity + (1.0 - a) * raw
            self._last, self._last_t = position, self.t
        return position, self.velocity.copy()

    def advance(self, volts: Array) -> None:
        """Queue each draw's command (NaN/inf -> 0 V, clamped) and integrate one sample."""
        volts = np.asarray(volts, dtype=float)
        accepted = np.where(np.isfinite(volts), np.clip(volts, -self.limits, self.limits), 0.0)
        self._queue.append(accepted)
        self.applied = self._queue.popleft()
        kernels.integrate_batch(self.kind, self.params, self.x, self.applied, self.dt,
                                self.substeps)
        self.steps += 1
        self.t = self.steps * self.dt


def run_batch(sim: BatchSimulation, controllers: Sequence[SwitchingController],
              duration: float) -> list[dict[str, np.ndarray]]:
    """run_closed_loop for every draw at once; one trace dict per draw (as Trace.arrays()).

    A draw whose controller faults ends there, as in run_closed_loop (its plant is still
    stepped with the others, but nothing more is recorded for it).
    """
    count = len(controllers)
    if count != len(sim.rigs):
        raise ValueError(f'{count} controllers for {len(sim.rigs)} rigs')
    samples = int(round(duration / sim.dt))
    n2 = 2 * sim.n
    xs = np.empty((samples, count, n2))
    measured = np.empty((samples, count, n2))
    volts = np.empty((samples, count))
    modes = np.empty((samples, count), dtype=object)
    length = np.full(count, samples)
    active = np.ones(count, dtype=bool)
    command = np.zeros(count)
    for k in range(samples):
        position, velocity = sim.sample()
        measured[k, :, :sim.n] = position
        measured[k, :, sim.n:] = velocity
        xs[k] = sim.x
        for i in np.flatnonzero(active):
            ctl = controllers[i]
            command[i] = ctl.update(measured[k, i], sim.dt)
            modes[k, i] = ctl.mode.value
            if ctl.mode == Mode.FAULT:
                active[i] = False
                length[i] = k + 1
        volts[k] = command
        command[~active] = 0.0
        sim.advance(command)
        if not active.any():
            length = np.minimum(length, k + 1)
            break
    t = np.array([i * sim.dt for i in range(samples)])  # the single simulator's t = steps * dt
    return [{'t': t[:length[i]], 'x': xs[:length[i], i], 'measured': measured[:length[i], i],
             'volts': volts[:length[i], i], 'mode': modes[:length[i], i].astype(str)}
            for i in range(count)]
