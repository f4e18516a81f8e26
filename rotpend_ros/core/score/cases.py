"""The cases of a benchmark: per controller the nominal run and seeded draws of each condition,
and the two configs (controller's, plant's) of a case."""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.score.conditions import condition, Disturbance, NOMINAL
from rotpend_ros.core.score.errors import ScoreError
from rotpend_ros.core.score.presets import check_controller
from rotpend_ros.core.studies.montecarlo import perturbed_values


@dataclass(frozen=True)
class Case:
    """One simulated run: a rig config (flat values), a controller, a disturbance, a draw.

    ``condition`` is the condition's name (:data:`~rotpend_ros.core.score.conditions.NOMINAL`
    for the nominal run).  ``policy`` (a picklable callable, observation -> action) runs
    instead of the configured controller
    (:class:`~rotpend_ros.core.control.policy.PolicyController`).
    """

    values: Mapping[str, Any]
    controller: str
    overrides: Mapping[str, Any]
    condition: str
    disturbance: Disturbance
    draw: int
    seed: int
    duration: float
    keep_trace: bool = False
    policy: Callable[[np.ndarray], Any] | None = None


def case_configs(values: Mapping[str, Any], overrides: Mapping[str, Any], d: Disturbance,
                 seed: int) -> tuple[RigConfig, RigConfig]:
    """(controller's config, plant's config) of a case: the controller's ``overrides`` on the
    nominal model at the case's rate; the plant gets the model error and the encoder noise."""
    overrides = dict(overrides)
    if d.sample_rate_hz is not None:
        overrides['timing.sample_rate_hz'] = d.sample_rate_hz
    cfg = RigConfig({**values, **overrides})
    plant_changes: dict[str, Any] = {'sensing.seed': int(seed % (2 ** 31))}
    if d.encoder_noise_counts > 0.0:
        plant_changes['sensing.noise_std_rad'] = (
            d.encoder_noise_counts * 2.0 * math.pi / cfg.values['sensing.counts_per_rev'])
    if d.model_spread > 0.0:
        factors = perturbed_values(cfg, np.random.default_rng(seed), d.model_spread)
        plant_changes.update({k: cfg.values[k] * f for k, f in factors.items()})
    plant_cfg = cfg.with_values(**{k.replace('.', '__'): v for k, v in plant_changes.items()})
    return cfg, plant_cfg


def case_seed(seed: int, tag: str, draw: int) -> int:
    """Seed of draw ``draw`` of the condition tagged ``tag`` (its label) in a benchmark of
    ``seed``.

    A stream of its own per (seed, condition, draw): benchmarks of different seeds share no
    draw (with seed + 1000 (condition index) + draw, seeds 0, 3 and 7 had shared 93-97 of 100),
    and a condition's draws do not depend on which other conditions run.
    """
    crc = zlib.crc32(tag.encode())  # stable across processes, unlike hash()
    return int(np.random.SeedSequence([seed, crc, draw]).generate_state(1)[0])


def make_cases(values: Mapping[str, Any], controllers: Mapping[str, Mapping[str, Any]],
               conditions: Sequence[str], draws: int, seed: int, duration: float,
               nominal_duration: float,
               policies: Mapping[str, Callable[[np.ndarray], Any]] | None = None) -> list[Case]:
    """Every case of a benchmark: per controller (name -> overrides) and per policy (name ->
    callable, after the controllers) the nominal run, then ``draws`` draws of each condition
    (by name; one draw for a deterministic condition).  Draw ``i`` of a condition gets the
    same seed for every controller and policy, so all meet the same plants and noise.

    Raises
    ------
    ScoreError
        A controller does not fit the rig, a policy has a controller's name, or a condition
        is unknown (the closest named).
    """
    for name, overrides in controllers.items():
        check_controller(name, overrides, values)
    runners: list[tuple[str, Mapping[str, Any], Any]] = [
        (name, overrides, None) for name, overrides in controllers.items()]
    for name, policy in (policies or {}).items():
        if name in controllers:
            raise ScoreError(f'policy {name!r} has the name of a controller of the run: '
                             'rename its file')
        runners.append((name, {}, policy))
    rows = [condition(c) for c in conditions]
    cases = []
    for name, overrides, policy in runners:
        cases.append(Case(values, name, overrides, NOMINAL, Disturbance(), 0, seed,
                          nominal_duration, keep_trace=True, policy=policy))
        for row in rows:
            d = row.disturbance
            for i in range(draws if d.random else 1):
                cases.append(Case(values, name, overrides, row.name, d, i,
                                  case_seed(seed, row.label, i), duration, policy=policy))
    return cases


def balance_start(values: Mapping[str, Any], offset_deg: float) -> dict[str, Any]:
    """``values`` with the simulator starting at rest near the balance equilibrium: the arm at
    0 and every pendulum ``offset_deg`` from its target (a balance-only benchmark)."""
    cfg = RigConfig(dict(values))
    target = cfg.target() + math.radians(offset_deg)
    return {**values, 'simulator.initial_state': [0.0, *map(float, target),
                                                  *([0.0] * (1 + len(target)))]}
