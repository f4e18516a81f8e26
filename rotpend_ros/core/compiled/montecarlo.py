"""The Monte-Carlo study of core/studies/montecarlo.py with all draws stepped together.

Same draws (seeded factors), same controllers (designed on the nominal model), same summary;
the plants run in one :class:`~rotpend_ros.core.compiled.batch.BatchSimulation`.
"""
from __future__ import annotations

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.compiled.batch import BatchSimulation, run_batch
from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.studies.montecarlo import Draw, perturbed_values


def perturbed_config(cfg: RigConfig, factors: dict[str, float]) -> RigConfig:
    """``cfg`` with each named parameter scaled by its factor (as core.montecarlo does).

    Flags (``plant.paper_inertia_terms``) are not scaled: core.montecarlo's draws include them
    and a scaled bool is refused by the schema.
    """
    changed = {k: cfg.values[k] * f for k, f in factors.items()
               if not isinstance(cfg.values[k], bool)}
    return cfg.with_values(**{k.replace('.', '__'): v for k, v in changed.items()})


def monte_carlo_batched(cfg: RigConfig, draws: int = 50, spread: float = 0.2, seed: int = 0,
                        duration: float = 13.0, fast_control: bool = True) -> list[Draw]:
    """core.montecarlo.monte_carlo with the plants batched (one process).

    ``fast_control``: each draw's controller is a FastSwitchingController (same law on floats,
    equal to the reference to rounding); False keeps the reference controllers.
    """
    rng = np.random.default_rng(seed)
    factors = [perturbed_values(cfg, rng, spread) for _ in range(draws)]
    rigs = [FastRig.from_rig(perturbed_config(cfg, f).rig()) for f in factors]
    controllers = []
    for _ in range(draws):
        controller = cfg.controller_core(cfg.rig())
        if fast_control:
            controller = FastSwitchingController.from_controller(controller)
        controller.enable(True)
        controllers.append(controller)
    timing = cfg.timing()
    sim = BatchSimulation(rigs, cfg.sensing(), cfg.dt, cfg.initial_state(),
                          timing.command_delay_samples, timing.substeps)
    traces = run_batch(sim, controllers, duration)
    return [Draw(i, factors[i], summarise(a['t'], a['x'][:, :cfg.n_dof], a['mode'],
                                          cfg.target(), hold_s=0.0))
            for i, a in enumerate(traces)]
