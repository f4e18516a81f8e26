"""run_closed_loop on plain floats.

:func:`run_closed_loop_fast` is :func:`~rotpend_ros.core.studies.closed_loop.run_closed_loop`
for a :class:`~rotpend_ros.core.sim.simulation.PlantSimulator` on a
:class:`~rotpend_ros.core.compiled.rig.FastRig` without angle noise: the encoder model
(``quantise``), the filtered-difference velocity (``VelocityEstimator.update``) and the command
timing (``accept``, ``advance``) are the reference's arithmetic in the same order on Python
floats, the plant step is the compiled kernel the FastRig already uses, and the trace goes into
preallocated arrays. The result equals run_closed_loop's bit for bit (test/test_fast.py), and
the simulator is left in the state run_closed_loop would leave it in. Anything else (noise, a
simulator subclass that disturbs the plant, a reference rig) runs run_closed_loop itself.
Hand-written rather than compiled as a whole: the controller is Python (its modes, catch and
observers are the reference code), so one loop per sample stays in Python either way.
The rig and controller forms the nodes run, and their lockstep loop on this one, live in
:mod:`rotpend_ros.core.node_forms`.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any, Callable

import numpy as np

from rotpend_ros.core.control.supervisor import Mode, SwitchingController
from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.measure.encoder import count_step
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.studies.closed_loop import run_closed_loop


class ArrayTrace:
    """A closed-loop trace already in arrays (what ``Trace.arrays()`` returns)."""

    def __init__(self, t: np.ndarray, x: np.ndarray, measured: np.ndarray, volts: np.ndarray,
                 mode: list[str]) -> None:
        self._arrays = {'t': t, 'x': x, 'measured': measured, 'volts': volts,
                        'mode': np.asarray(mode)}

    def arrays(self) -> dict[str, np.ndarray]:
        """The trace as numpy arrays (keys t, x, measured, volts, mode)."""
        return self._arrays


def fast_path_applies(sim: PlantSimulator) -> bool:
    """Whether :func:`run_closed_loop_fast` can take ``sim`` (else it runs the reference)."""
    return (type(sim) is PlantSimulator and isinstance(sim.rig, FastRig)
            and sim.sensing_params.noise_std_rad == 0.0)


def run_closed_loop_fast(sim: PlantSimulator, controller: SwitchingController,
                         duration: float, delivered: Callable[[], bool] | None = None
                         ) -> Any:
    """Sample, control and advance for ``duration`` s, as run_closed_loop; returns a trace
    with ``arrays()`` (an :class:`ArrayTrace`, or the reference's Trace where the fast path
    does not apply)."""
    if not fast_path_applies(sim):
        return run_closed_loop(sim, controller, duration, delivered)
    rig: FastRig = sim.rig  # type: ignore[assignment]
    n, dt = rig.n_dof, sim.dt
    samples = int(round(duration / dt))
    step = count_step(sim.sensing_params.counts_per_rev)
    smoothing = -2.0 * math.pi * sim.estimator.velocity.cutoff_hz  # (-2 pi f_c) dt, as there
    reference = sim.estimator.reference.tolist()
    reference_counts = [round(r / step) for r in reference]
    est = sim.estimator.velocity
    last, last_t, vel = est._last.tolist(), est._last_t, est.velocity.tolist()
    limit = rig.voltage_limit
    kind, packed, substeps = rig.kind, rig.packed, sim.substeps
    queue = deque(sim._queue)
    x, steps, applied = sim.x, sim.steps, sim.applied
    t = sim.t
    ts, volts_out = np.empty(samples), np.empty(samples)
    xs, measured_out = np.empty((samples, 2 * n)), np.empty((samples, 2 * n))
    modes: list[str] = []
    rejected = clamped = 0
    volts = 0.0
    unseen = 0
    length = samples
    for k in range(samples):
        # PlantSimulator.sample: quantise, then VelocityEstimator.update
        xl = x.tolist()
        pos = [reference[i] + (round(xl[i] / step) - reference_counts[i]) * step
               for i in range(n)]
        if t > last_t:
            h = t - last_t
            a = math.exp(smoothing * h)
            vel = [a * v + (1.0 - a) * ((p - q) / h) for v, p, q in zip(vel, pos, last)]
            last, last_t = pos, t
        measured = np.array(pos + vel)
        if delivered is None or delivered():
            if unseen:  # as run_closed_loop: what the stamps say was missed
                controller.missed(unseen)
                unseen = 0
            volts = controller.update(measured, dt)
        else:
            unseen += 1
        ts[k] = t
        xs[k] = x
        measured_out[k] = measured
        volts_out[k] = volts
        modes.append(controller.mode.value)
        # PlantSimulator.accept, then advance
        if not math.isfinite(volts):
            rejected += 1
            accepted = 0.0
        else:
            accepted = max(-limit, min(limit, float(volts)))
            clamped += accepted != volts
        queue.append(accepted)
        applied = queue.popleft()
        x = kernels.integrate(kind, packed, x, applied, dt, substeps)
        steps += 1
        t = steps * dt
        if controller.mode == Mode.FAULT:
            length = k + 1
            break
    sim.x, sim.steps, sim.t, sim.applied, sim._queue = x, steps, t, applied, queue
    sim.commands_rejected += rejected
    sim.commands_clamped += clamped
    est._last, est._last_t, est.velocity = np.array(last), last_t, np.array(vel)
    return ArrayTrace(ts[:length], xs[:length], measured_out[:length], volts_out[:length],
                      modes)
