"""analyze: linear model, controllability, LQR and voltage headroom of a rig at an equilibrium.

    analyze --config config/double_parallel.yaml --equilibrium 0,pi [--json]

``--equilibrium`` lists the pendulum angles (rad; 'pi', '-pi', 'pi/2', '2*pi' and numbers are
understood); the arm is at 0.  Without it the config's balance target is used.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from typing import Sequence

import numpy as np

from rotpend_ros.core.studies.analysis import analyze
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.schema import ConfigError

_ANGLE = re.compile(r'^([+-]?)(\d*\.?\d*(?:[eE][+-]?\d+)?)\*?(pi)?(?:/(\d+\.?\d*))?$')


def parse_angle(text: str) -> float:
    """'pi', '-pi/2', '2*pi', '0.5' -> rad."""
    match = _ANGLE.match(text.strip().lower())
    if not match or not (match.group(2) or match.group(3)):
        raise argparse.ArgumentTypeError(f'not an angle: {text!r}')
    sign, number, pi, divisor = match.groups()
    value = float(number) if number else 1.0
    value *= math.pi if pi else 1.0
    value /= float(divisor) if divisor else 1.0
    return -value if sign == '-' else value


def parse_angles(text: str) -> list[float]:
    """Comma-separated pendulum angles."""
    return [parse_angle(t) for t in text.split(',')]


def format_text(report: dict) -> str:
    """Readable report."""
    np.set_printoptions(precision=4, suppress=False, linewidth=110)
    lines = [f"equilibrium (rad): {report['equilibrium']}",
             'state: ' + ', '.join(report['state']) + '; input: ' + report['input'],
             'A =', str(np.array(report['A'])), 'B =', str(np.array(report['B'])),
             'open-loop eigenvalues: ' + eig_text(report['open_loop_eigenvalues']),
             f"controllable: {report['controllable']}"]
    if report['K'] is not None:
        lines += [f"LQR: {report['design']} (dt = {report['dt']} s)",
                  f"K = {np.array(report['K'])}, k_delay = {report['k_delay']:.4g}",
                  'closed-loop eigenvalues (z): ' + eig_text(report['closed_loop_eigenvalues']),
                  'closed-loop eigenvalues (s = ln z / dt): '
                  + eig_text(report['closed_loop_eigenvalues_s'])]
        for name, tilt in report['max_tilt_deg'].items():
            lines.append(f"largest {name} tilt within {report['voltage_limit']:g} V: "
                         f'{tilt:.3g} deg ({report["peak_volts_per_deg"][name]:.3g} V/deg)')
    lines += [f'WARNING: {w}' for w in report['warnings']]
    return '\n'.join(lines)


def eig_text(values: list[list[float]]) -> str:
    """[re, im] pairs as complex numbers."""
    return ', '.join(f'{re:.4g}{im:+.4g}j' if im else f'{re:.4g}' for re, im in values)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (1 for a bad config)."""
    parser = argparse.ArgumentParser(prog='analyze', description=__doc__.split('\n')[0])
    parser.add_argument('--config', required=True, help='rig params file (YAML)')
    parser.add_argument('--equilibrium', type=parse_angles, default=None,
                        help="pendulum angles, rad, e.g. '0,pi' (default: the config's target)")
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    try:
        cfg = RigConfig.from_file(args.config)
    except (ConfigError, OSError) as err:
        print(f'analyze: {err}', file=sys.stderr)
        return 1
    angles = cfg.target() if args.equilibrium is None else np.asarray(args.equilibrium)
    if len(angles) != cfg.n_dof - 1:
        print(f'analyze: {cfg.plant_type} needs {cfg.n_dof - 1} pendulum angles, '
              f'got {len(angles)}', file=sys.stderr)
        return 1
    try:
        report = analyze(cfg, angles).as_dict()
    except ValueError as err:  # not an equilibrium, or a failing LQR design
        print(f'analyze: {err}', file=sys.stderr)
        return 1
    print(json.dumps(report) if args.json else format_text(report))
    return 0


if __name__ == '__main__':
    sys.exit(main())
