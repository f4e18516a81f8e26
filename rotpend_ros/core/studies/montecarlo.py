"""Robustness study: the nominal controller against plants whose parameters are off.

Every physical parameter of the plant and the actuator's torque gains are scaled by an
independent uniform factor in [1 - spread, 1 + spread]; the controller is still designed on the
nominal model, as on a rig whose parameters were identified imperfectly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from rotpend_ros.core.config import ACTUATOR_TYPES, RigConfig
from rotpend_ros.core.studies.metrics import BalanceSummary, summarise
from rotpend_ros.core.schema import specs_of
from rotpend_ros.core.studies.closed_loop import run_configured
from rotpend_ros.core.studies.executor import Executor

# Not physical properties of the rig: left at their nominal values.
UNPERTURBED = {'plant.g', 'plant.coulomb_smoothing', 'plant.type', 'actuator.current_limit'}


@dataclass(frozen=True)
class Draw:
    """One perturbed plant and its outcome."""

    index: int
    factors: dict[str, float]
    summary: BalanceSummary


def perturbed_values(cfg: RigConfig, rng: np.random.Generator, spread: float
                     ) -> dict[str, float]:
    """Random scale factors for every perturbable plant and actuator parameter (the
    physical values: floats; a switch such as ``paper_inertia_terms`` is not scaled)."""
    specs = specs_of(cfg.entry.params, 'plant')
    specs += specs_of(ACTUATOR_TYPES[cfg.values['actuator.type']][0], 'actuator')
    names = [s.name for s in specs if type(s.default) is float]
    return {name: float(rng.uniform(1.0 - spread, 1.0 + spread))
            for name in names if name not in UNPERTURBED}


def simulate(cfg: RigConfig, plant_cfg: RigConfig, duration: float) -> BalanceSummary:
    """Swing-up and balance of ``plant_cfg``'s plant by ``cfg``'s (nominal) controller."""
    a = run_configured(cfg, duration, plant_rig=plant_cfg.rig())
    return summarise(a['t'], a['x'][:, :cfg.n_dof], a['mode'], cfg.target(), hold_s=0.0)


def _run_draw(args: tuple[Mapping[str, Any], int, dict[str, float], float]) -> Draw:
    values, index, factors, duration = args
    cfg = RigConfig(values)
    changed = {k: cfg.values[k] * f for k, f in factors.items()}
    return Draw(index, factors, simulate(cfg, cfg.with_values(
        **{k.replace('.', '__'): v for k, v in changed.items()}), duration))


def monte_carlo(cfg: RigConfig, draws: int = 50, spread: float = 0.2, seed: int = 0,
                duration: float = 13.0, executor: Executor | None = None) -> list[Draw]:
    """Swing-up and balance of ``draws`` perturbed plants (seeded), ``duration`` s each, where
    ``executor`` says (default: two local processes).  The factors are drawn here, so a draw
    is the same wherever it runs."""
    rng = np.random.default_rng(seed)
    jobs = [(dict(cfg.values), i, perturbed_values(cfg, rng, spread), duration)
            for i in range(draws)]
    return (executor or Executor()).map(_run_draw, jobs, 'montecarlo')


def succeeded(draw: Draw, settle_by_s: float, duration: float) -> bool:
    """Within 2 deg of the target from ``settle_by_s`` at the latest until the end."""
    s = draw.summary
    return (s.time_to_settle_s is not None and s.time_to_settle_s <= settle_by_s
            and s.held_s >= duration - settle_by_s - 0.01)


def success_rate(results: list[Draw], settle_by_s: float, duration: float) -> float:
    """Fraction of draws that settled by ``settle_by_s`` and stayed (see :func:`succeeded`)."""
    return sum(succeeded(d, settle_by_s, duration) for d in results) / max(1, len(results))
