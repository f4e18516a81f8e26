"""`score`: leaderboard of controllers per rig: nominal performance and a robustness table.

Each controller (a preset: config/controllers/<name>.yaml, config overrides; or configured) and
each policy (``--policy``: a file of a policy trained on the gym environments, scored under its
file's stem) runs from hanging rest on the nominal model, then over seeded draws of every
robustness condition; the same draw meets every controller.  A balance-only policy is scored
with ``--start balance``: every run of the table then starts at rest with the pendulums
``--balance-start-deg`` from upright, and the table says so.  Prints the table, writes JSON and
one PNG.

A policy file is a linear policy (``.npz``: core/control/policy.LinearPolicy) or a
stable-baselines3 model (``.zip``, optional dependency: envs/sb3.py).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from rotpend_ros.core.config import read_params_file
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.control.policy import LinearPolicy, PolicyError
from rotpend_ros.core.score.cases import balance_start, make_cases
from rotpend_ros.core.score.conditions import CONDITIONS, condition, NOMINAL
from rotpend_ros.core.score.conditions import label as condition_label
from rotpend_ros.core.score.errors import ScoreError
from rotpend_ros.core.score.presets import (controller_overrides, default_controllers,
                                            read_presets)
from rotpend_ros.core.score.runner import Outcome, run_cases, success_table
from rotpend_ros.core.studies import executor as study_executor
from rotpend_ros.results import command_line, publish
from rotpend_ros.ros.paths import config_file

#: nominal figures in the table: (field, label, format)
ROWS = (('success', 'success', '{}'), ('settle_s', 'within 2 deg and held from, s', '{:.2f}'),
        ('balance_s', 'balance mode from, s', '{:.2f}'), ('peak_volts', 'peak |u|, V', '{:.1f}'),
        ('energy', 'energy int u^2 dt, V^2 s', '{:.0f}'),
        ('smoothness', 'RMS du per sample in balance, V', '{:.3f}'),
        ('max_step_steady', 'max |du| steady, V', '{:.2f}'),
        ('arm_excursion_deg', 'arm excursion, deg', '{:.0f}'),
        ('arm_return_s', 'arm within 2 deg from (after catch), s', '{:.2f}'),
        ('rms_pendulum_deg', 'steady RMS pendulum, deg', '{:.3f}'),
        ('arm_error_deg', 'steady RMS arm error, deg', '{:.2f}'),
        ('rms_volts', 'steady RMS command, V', '{:.3f}'))

#: the figures of every run the JSON file lists (--out), draw for draw
RUN_FIELDS = ('success', 'settle_s', 'balance_s', 'peak_volts', 'energy')


def resolve_config(name: str) -> Path:
    """A config given as a path, or as the name of a shipped one (``furuta``)."""
    path = Path(name)
    if path.is_file():
        return path
    shipped = config_file('furuta.yaml').parent  # the source tree's, else the installed one
    if (shipped / f'{name}.yaml').is_file():
        return shipped / f'{name}.yaml'
    known = ', '.join(sorted(p.stem for p in shipped.glob('*.yaml')))
    raise ScoreError(f'unknown rig {name!r}: no such file, and not a shipped config ({known})')


def load_policy(path: Path) -> Any:
    """The policy of a file: a linear policy (.npz) or a stable-baselines3 model (.zip).

    Raises
    ------
    PolicyError
        Another suffix, or a file that cannot be read (named).
    """
    if path.suffix == '.npz':
        return LinearPolicy.load(path)
    if path.suffix == '.zip':
        from rotpend_ros.envs.sb3 import SB3Policy  # optional dependency
        return SB3Policy(path).check()
    raise PolicyError(f'policy {path}: a policy file is .npz (a linear policy) or .zip '
                      '(a stable-baselines3 model)')


def start_text(start: str, offset_deg: float) -> str:
    """The table's line on where the runs start."""
    if start == 'balance':
        return (f'start: at rest, every pendulum {offset_deg:g} deg from upright (balance only, '
                'no swing-up)')
    return 'start: hanging at rest (swing-up, then balance)'


def _fmt(value: Any, form: str) -> str:
    return '-' if value is None else form.format(value)


def table(rig: str, outcomes: Sequence[Outcome], controllers: Sequence[str],
          conditions: Sequence[str], draws: int, start: str = '') -> str:
    """The leaderboard of one rig as aligned text (``start``: a line on where runs start)."""
    nominal = {o.controller: o.performance for o in outcomes if o.condition == NOMINAL}
    rates = success_table(outcomes)
    width = max(len(label) for _, label, _ in ROWS) + 2
    lines = [f'## {rig}'] + ([start] if start else []) + [
        ' ' * width + ''.join(f'{c:>12}' for c in controllers)]
    for key, label, form in ROWS:
        lines.append(f'{label:<{width}}' + ''.join(
            f'{_fmt(getattr(nominal[c], key), form):>12}' for c in controllers))
    for cond in conditions:
        n = draws if CONDITIONS[cond].disturbance.random else 1
        row = f'{condition_label(cond)} ({n} draw{"s" if n > 1 else ""}), %'
        lines.append(f'{row:<{width}}' + ''.join(
            f'{100.0 * rates[cond][c]:>12.0f}' for c in controllers))
    return '\n'.join(lines)


def plot(path: Path, results: dict[str, list[Outcome]],
         controllers: dict[str, Sequence[str]], conditions: Sequence[str]) -> None:
    """One PNG: robustness success per condition and controller, one panel per rig."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)
    import numpy as np
    fig, axes = plt.subplots(len(results), 1, figsize=(10, 3.5 * len(results)), squeeze=False)
    for ax, (rig, outcomes) in zip(axes[:, 0], results.items()):
        rates = success_table(outcomes)
        rows = [NOMINAL] + list(conditions)
        pos = np.arange(len(rows))
        w = 0.8 / max(1, len(controllers[rig]))
        for i, c in enumerate(controllers[rig]):
            ax.bar(pos + i * w, [100.0 * rates[r][c] for r in rows], w, label=c)
        ax.set_xticks(pos + 0.4 - w / 2, [condition_label(r) for r in rows], rotation=30,
                      ha='right', fontsize=8)
        ax.set_ylabel('success, %')
        ax.set_ylim(0, 105)
        ax.set_title(rig)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit 1 with a one-line message on an unknown rig or controller."""
    presets = read_presets(config_file('controllers'))
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--config', action='append', help='rig config file or shipped name '
                    '(repeatable; default: furuta)')
    ap.add_argument('--controller', action='append',
                    help='controller (repeatable; default: every preset written for the rig, '
                    'else configured): ' + ', '.join(presets))
    ap.add_argument('--condition', action='append', metavar='NAME',
                    # argparse %-formats help: the labels' own % signs doubled
                    help=('robustness condition (repeatable; default: all): '
                          + '; '.join(f'{c.name} ({c.label})' for c in CONDITIONS.values())
                          ).replace('%', '%%'))
    ap.add_argument('--policy', action='append', type=Path, metavar='FILE',
                    help='a trained policy scored like a controller, named after the file '
                    '(repeatable): .npz linear policy or .zip stable-baselines3 model')
    ap.add_argument('--start', choices=['hanging', 'balance'], default='hanging',
                    help='where every run starts: hanging at rest (swing-up; default) or near '
                    'upright (balance only: what a balance policy needs)')
    ap.add_argument('--balance-start-deg', type=float, default=3.0,
                    help='--start balance: every pendulum this far from upright, deg')
    ap.add_argument('--draws', type=int, default=20, help='draws per random condition')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--duration', type=float, default=10.0, help='s per robustness run')
    ap.add_argument('--nominal-duration', type=float, default=10.0, help='s, nominal run')
    ap.add_argument('--json', action='store_true', help='print the results as JSON on stdout')
    ap.add_argument('--out', type=Path, default=Path('out/score.json'),
                    help='JSON file (the PNG lands beside it)')
    ap.add_argument('--results', type=Path, help='also write the generated results page '
                    'score.md (and score.json) into this directory (make score: doc/results)')
    study_executor.add_arguments(ap)
    a = ap.parse_args(argv)
    conditions = a.condition or list(CONDITIONS)
    executor = study_executor.from_arguments(a)
    try:
        for name in conditions:
            condition(name)  # an unknown name stops here, before any rig is read
        if a.draws < 1:
            raise ScoreError(f'--draws must be at least 1, got {a.draws}')
        policies = {path.stem: load_policy(path) for path in a.policy or []}
        balance_only = sorted(n for n, p in policies.items()
                              if getattr(p, 'task', 'balance') == 'balance')
        if balance_only and a.start != 'balance':
            raise ScoreError(f'policy {balance_only[0]!r} balances only (task balance): add '
                             '--start balance (every run then starts near upright)')
        rigs, controllers = {}, {}
        for name in a.config or ['furuta']:
            path = resolve_config(name)
            values = read_params_file(path)
            if a.start == 'balance':
                values = balance_start(values, a.balance_start_deg)
            names = a.controller or default_controllers(presets, values)
            controllers[path.stem] = names + list(policies)
            rigs[path.stem] = make_cases(
                values, {n: controller_overrides(n, presets) for n in names}, conditions,
                a.draws, a.seed, a.duration, a.nominal_duration, policies)
        start = time.perf_counter()
        results = {rig: run_cases(cases, executor) for rig, cases in rigs.items()}
    except (ScoreError, ConfigError, PolicyError, study_executor.ExecutorError) as err:
        print(f'score: {err}', file=sys.stderr)
        return 1
    wall = time.perf_counter() - start
    report = {'seed': a.seed, 'draws': a.draws, 'duration_s': a.duration, 'wall_s': wall,
              'start': start_text(a.start, a.balance_start_deg),
              'policies': {name: str(path) for name, path in
                           zip(policies, a.policy or [])},
              'rigs': {rig: {'nominal': {o.controller: o.performance.as_dict()
                                         for o in outs if o.condition == NOMINAL},
                             'success': success_table(outs)}
                       for rig, outs in results.items()}}
    # every run, draw for draw (the out file only; the results page keeps the tables' figures)
    runs = {rig: [[o.controller, o.condition, o.draw]
                  + [getattr(o.performance, k) for k in RUN_FIELDS] for o in outs]
            for rig, outs in results.items()}
    fields = ['controller', 'condition', 'draw', *RUN_FIELDS]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({**report, 'run_fields': fields, 'runs': runs}, indent=1)
                     + '\n', encoding='utf-8')
    png = a.out.with_suffix('.png')
    plot(png, results, controllers, conditions)
    tables = [table(rig, outs, controllers[rig], conditions, a.draws,
                    start_text(a.start, a.balance_start_deg))
              for rig, outs in results.items()]
    text = '\n\n'.join(tables)
    if a.results:
        page = publish(a.results, 'score', 'Controller benchmark (score)',
                       command_line('score', argv),
                       report, text)
        print(f'results page {page}', file=sys.stderr)
    if a.json:
        print(json.dumps(report))
    else:
        print(text)
        print(f'({wall:.0f} s wall on {executor.describe()}; JSON {a.out}, PNG {png})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
