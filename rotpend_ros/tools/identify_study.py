"""identify_study: what identification buys, on seeded off-model Furuta rigs (core simulation).

    python -m rotpend_ros.tools.identify_study --seeds 20 [--config config/furuta.yaml] [--json]

Each rig differs from the config by 10-30 % in m2, l21, i2x, i2z, i1z, k_a, the arm, motor and
pendulum friction (core/identification/study.py); the experiments run on it, identify fits
it (m2 and l21 measured), and the swing-up from hanging rest is run with the controller
designed on the nominal YAML and on the identified one. Prints the truth / nominal /
identified table of the first rig, the success rate and settle times of both controllers, and
per parameter how many rigs were identified within tolerance (5 %, friction terms 20 %).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.study import MEASURED, OFF_MODEL, run_study, StudyRow
from rotpend_ros.core.studies import executor as study_executor
from rotpend_ros.ros.paths import config_file

DEFAULT_CONFIG = config_file('furuta.yaml')


def table(cfg: RigConfig, row: StudyRow) -> list[str]:
    """Markdown rows: parameter, truth, nominal, identified (error against the truth)."""
    lines = ['| parameter | truth | nominal (YAML) | identified | error |',
             '|---|---|---|---|---|']
    for key in OFF_MODEL:
        truth, got = row.truth[key], row.identified.get(key, float('nan'))
        lines.append(f'| `{key}` | {truth:.5g} | {cfg.values[key]:.5g} | {got:.5g} | '
                     f'{100 * (got - truth) / truth:+.1f} % |')
    return lines


def tolerance(key: str) -> float:
    """Relative tolerance of ``key``: rigid-body and drive 5 %, friction 20 %."""
    return 0.2 if 'coulomb' in key.lower() or 'viscous' in key.lower() else 0.05


def spread(rows: Sequence[StudyRow]) -> list[str]:
    """Markdown rows: per fitted parameter, seeds within tolerance and the largest error.

    Arm and motor Coulomb friction are compared as their sum (only it is identifiable)."""
    def error(r: StudyRow, key: str) -> float:
        if key == 'arm + motor Coulomb':
            keys = ('plant.arm_coulomb', 'plant.motor_coulomb')
            return sum(r.identified[k] for k in keys) / sum(r.truth[k] for k in keys) - 1.0
        return r.identified[key] / r.truth[key] - 1.0

    done = [r for r in rows if r.identified]
    keys = [k for k in OFF_MODEL if k not in MEASURED and 'arm_coulomb' not in k
            and 'motor_coulomb' not in k] + ['arm + motor Coulomb']
    lines = ['| parameter | seeds within tolerance | largest error |', '|---|---|---|']
    for key in keys:
        errors = np.array([error(r, key) for r in done])
        tol = tolerance(key)
        within = int(np.sum(np.abs(errors) <= tol))
        worst = errors[np.argmax(np.abs(errors))] if len(errors) else float('nan')
        lines.append(f'| `{key}` (+-{100 * tol:.0f} %) | {within}/{len(rows)} | '
                     f'{100 * worst:+.1f} % |')
    return lines


def outcome(times: list[float | None]) -> str:
    """'k/n, median settle x s'."""
    ok = [t for t in times if t is not None]
    median = f', median settle {np.median(ok):.2f} s' if ok else ''
    return f'{len(ok)}/{len(times)} swing up and stay within 2 deg by 8 s{median}'


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: prints the tables (and one JSON line with --json)."""
    ap = argparse.ArgumentParser(prog='identify_study', description=__doc__.splitlines()[0])
    ap.add_argument('--config', type=Path, default=DEFAULT_CONFIG)
    ap.add_argument('--seeds', type=int, default=20)
    study_executor.add_arguments(ap, workers=min(2, os.cpu_count() or 1))
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    cfg = RigConfig.from_file(str(a.config))
    try:
        rows = run_study(cfg, range(a.seeds), study_executor.from_arguments(a))
    except study_executor.ExecutorError as err:
        print(f'identify_study: {err}', file=sys.stderr)
        return 1
    print('\n'.join(table(cfg, rows[0])))
    print(f'nominal YAML:    {outcome([r.nominal_settle_s for r in rows])}')
    print(f'identified YAML: {outcome([r.identified_settle_s for r in rows])}')
    print('\n'.join(spread(rows)))
    for r in rows:
        if r.error:
            print(f'seed {r.seed}: identification failed: {r.error}')
    if a.json:
        print(json.dumps({'seeds': a.seeds,
                          'nominal_settle_s': [r.nominal_settle_s for r in rows],
                          'identified_settle_s': [r.identified_settle_s for r in rows],
                          'errors': {r.seed: r.error for r in rows if r.error}}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
