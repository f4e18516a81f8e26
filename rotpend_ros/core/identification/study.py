"""Sim-to-real study: off-model rigs, identified in the core simulation, controlled by the
nominal and by the identified YAML.

A seeded "real" rig differs from the base config by 10-30 % in each of :data:`OFF_MODEL` (the
parameters a datasheet never gets right). The study runs the excitation experiments on it,
identifies, and swings it up from hanging rest with the controller designed on the nominal
config and on the identified one, so a table shows what identification buys.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from rotpend_ros.core.identification import experiments as ex
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.fit import identify
from rotpend_ros.core.identification.recorded import IdentificationError, Trajectory
from rotpend_ros.core.identification.validation import identified_config
from rotpend_ros.core.studies.executor import Executor
from rotpend_ros.core.studies.montecarlo import simulate

#: what a real Furuta rig differs in from config/furuta.yaml (each off by 10-30 %)
OFF_MODEL = ('plant.m2', 'plant.l21', 'plant.i2x', 'plant.i2z', 'plant.i1z', 'actuator.k_a',
             'plant.arm_coulomb', 'plant.motor_coulomb', 'plant.pendulum_viscous',
             'plant.pendulum_coulomb')
#: measured on the bench: the scale anchor (the pendulum weighed, its centre of mass found)
MEASURED = ('plant.m2', 'plant.l21')


def off_model_values(cfg: RigConfig, seed: int, keys: tuple[str, ...] = OFF_MODEL,
                     low: float = 0.1, high: float = 0.3) -> dict[str, float]:
    """Each of ``keys`` times 1 +- U(low, high), the sign random too (seeded)."""
    rng = np.random.default_rng(seed)
    return {k: float(cfg.values[k] * (1.0 + rng.uniform(low, high) * rng.choice([-1.0, 1.0])))
            for k in keys}


def write_params_file(values: Mapping[str, Any], path: str | Path, header: str = '') -> None:
    """Flat config keys as a params file every node loads (``/**: ros__parameters:``)."""
    nested: dict[str, Any] = {}
    for key, value in values.items():
        if value is None or value in ((), []):  # "not set": the schema's default applies
            continue  # (and ROS cannot type an empty list in a params file)
        node = nested
        *sections, leaf = key.split('.')
        for s in sections:
            node = node.setdefault(s, {})
        node[leaf] = list(value) if isinstance(value, tuple) else value
    text = yaml.safe_dump({'/**': {'ros__parameters': nested}}, sort_keys=False)
    Path(path).write_text(''.join(f'# {line}\n' for line in header.splitlines()) + text,
                          encoding='utf-8')


def experiments(cfg: RigConfig) -> dict[str, ex.Experiment]:
    """The identification runs (fit) and the held-out one, designed on the base model."""
    rig, limits = cfg.rig(), ex.ExperimentLimits.from_config(cfg)
    return {'free_decay': ex.FreeDecay(rig, limits, decay_time=40.0),
            'arm_chirp': ex.ArmChirp(rig, limits, duration=20.0),
            'friction_sweep': ex.FrictionSweep(rig, limits)}


@dataclass(frozen=True)
class StudyRow:
    """One off-model rig: its truth, the identified values, both controllers' outcomes."""

    seed: int
    truth: dict[str, float]
    identified: dict[str, float]
    nominal_settle_s: float | None
    identified_settle_s: float | None
    error: str = ''


def study_rig(values: Mapping[str, Any], seed: int, duration: float = 10.0,
              settle_by_s: float = 8.0) -> StudyRow:
    """Identify one seeded off-model rig in the core simulation and swing it up both ways."""
    cfg = RigConfig(dict(values))
    truth = off_model_values(cfg, seed)
    true_cfg = cfg.with_values(**{k.replace('.', '__'): v for k, v in truth.items()})
    runs: list[Trajectory] = []
    for name, experiment in experiments(cfg).items():
        runs.append(ex.run_experiment(true_cfg.plant_simulator(), experiment, 120.0,
                                      source=name))
    measured = {k: truth[k] for k in MEASURED}
    try:
        result = identify(cfg, runs, measured=measured)
    except IdentificationError as err:
        return StudyRow(seed, truth, {}, _settle(cfg, true_cfg, duration, settle_by_s), None,
                        str(err))
    fitted = identified_config(cfg, result)
    return StudyRow(seed, truth, {k: fitted.values[k] for k in truth},
                    _settle(cfg, true_cfg, duration, settle_by_s),
                    _settle(fitted, true_cfg, duration, settle_by_s))


def _settle(controller_cfg: RigConfig, plant_cfg: RigConfig, duration: float,
            settle_by_s: float) -> float | None:
    """Time to within 2 deg and held to the end (None: not by ``settle_by_s``)."""
    s = simulate(controller_cfg, plant_cfg, duration)
    ok = s.time_to_settle_s is not None and s.time_to_settle_s <= settle_by_s
    return s.time_to_settle_s if ok else None


def _job(args: tuple[Mapping[str, Any], int]) -> StudyRow:
    return study_rig(*args)


def run_study(cfg: RigConfig, seeds: range, executor: Executor | None = None
              ) -> list[StudyRow]:
    """:func:`study_rig` for every seed, where ``executor`` says (default: two local
    processes)."""
    jobs = [(dict(cfg.values), seed) for seed in seeds]
    return (executor or Executor()).map(_job, jobs, 'identify_study')
