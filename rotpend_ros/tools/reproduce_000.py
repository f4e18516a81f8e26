"""Reproduce paper 000's zero-input responses (Figs. 3 and 4) and measure periods and decay.

    reproduce_000 [--config config/double_parallel.yaml] [--out out/reproduce_000] [--short]

Fig. 3: both pendulums released 68 and 70 deg from upright (paper convention) with V = 0 (the
motor's back-EMF still brakes the disc); they swing about hanging.  Nonlinear model, with the
rods' rotational term restored (ERRATA) and, for comparison, with the paper's own eq 2.
Fig. 4: released at 175 and 178 deg: a small oscillation about hanging, nonlinear model and the
linear model eq 30 (our linearisation at (0, pi, pi)).  ERRATA expects periods near 1.19 s and
0.98 s.  Angles are plotted in the paper's convention (beta_paper = -beta_project).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Sequence

import control
import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.studies.oscillation import measure
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.ros.paths import config_file
from rotpend_ros.plotting import plt

DEFAULT_CONFIG = config_file('double_parallel.yaml')
CASES = {'fig3': (68.0, 70.0), 'fig4': (175.0, 178.0)}


def paper_to_project(beta_paper_deg: Sequence[float]) -> Array:
    """Initial state at rest from the paper's pendulum angles (deg): beta_project = -beta."""
    return np.concatenate([[0.0], -np.radians(beta_paper_deg), np.zeros(3)])


def free_response(cfg: RigConfig, x0: Array, duration: float, dt: float = 1e-3
                  ) -> tuple[Array, Array]:
    """Zero-input (V = 0) nonlinear response: times (s) and states."""
    rig = cfg.rig()
    steps = int(round(duration / dt))
    xs = np.empty((steps + 1, len(x0)))
    xs[0] = x0
    for k in range(steps):
        xs[k + 1] = rig.step(xs[k], 0.0, dt)
    return np.arange(steps + 1) * dt, xs


def linear_response(cfg: RigConfig, x0: Array, duration: float, dt: float = 1e-3
                    ) -> tuple[Array, Array]:
    """Response of the linear model at hanging (paper eq 30) from ``x0`` (python-control)."""
    q_eq = np.array([0.0, math.pi, math.pi])
    a, b = cfg.rig().linearise(q_eq)
    sys_lin = control.ss(a, b, np.eye(6), np.zeros((6, 1)))
    t = np.arange(int(round(duration / dt)) + 1) * dt
    deviation = x0 - np.concatenate([q_eq, np.zeros(3)])
    deviation[1:3] = wrap_angle(deviation[1:3])  # -pi is pi
    response = control.initial_response(sys_lin, T=t, X0=deviation)
    return t, np.asarray(response.states).T + np.concatenate([q_eq, np.zeros(3)])


def hanging_deviation(x: Array, joint: int) -> Array:
    """Pendulum angle from hanging, rad, wrapped to [-pi, pi) (what oscillates about zero)."""
    return wrap_angle(x[:, joint] - math.pi)


def paper_angle_deg(x: Array, joint: int) -> Array:
    """Pendulum angle in the paper's convention, deg, in [0, 360)."""
    return np.degrees(-x[:, joint]) % 360.0


def reproduce(config: Path, duration: float) -> dict:
    """Run both figures; returns every curve and the measured periods and decay."""
    correct = RigConfig.from_file(config, {'plant.paper_inertia_terms': False})
    paper = RigConfig.from_file(config, {'plant.paper_inertia_terms': True})
    runs: dict = {}
    for name, angles in CASES.items():
        x0 = paper_to_project(angles)
        models = {'nonlinear (ERRATA term restored)': free_response(correct, x0, duration)}
        if name == 'fig3':
            models['nonlinear (paper eq 2)'] = free_response(paper, x0, duration)
        else:
            models['linear (eq 30)'] = linear_response(correct, x0, duration)
        runs[name] = {'initial_deg': angles, 'models': models}
    return runs


def summary(runs: dict) -> dict:
    """Period (s), amplitude ratio per cycle and damping ratio per pendulum and model."""
    out: dict = {}
    for name, run in runs.items():
        for model, (t, x) in run['models'].items():
            for j in (1, 2):
                osc = measure(t, hanging_deviation(x, j))
                out[f'{name} {model} pendulum{j}'] = {
                    'period_s': osc.period, 'amplitude_ratio_per_cycle': osc.amplitude_ratio,
                    'damping_ratio': osc.damping_ratio,
                    'amplitude_deg': math.degrees(osc.first_peak)}
    return out


def plot(runs: dict, out: Path) -> list[Path]:
    """One PNG per figure: beta_1 and beta_2 (paper convention) against time."""
    paths = []
    for name, run in runs.items():
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
        for model, (t, x) in run['models'].items():
            for j, ax in zip((1, 2), axes):
                ax.plot(t, paper_angle_deg(x, j), lw=1.0, label=model)
        for j, ax in zip((1, 2), axes):
            ax.set_ylabel(f'beta_{j} (deg, paper)')
            ax.grid(True, alpha=0.3)
            ax.legend(loc='upper right', fontsize=8)
        axes[-1].set_xlabel('time (s)')
        b1, b2 = run['initial_deg']
        fig.suptitle(f'Paper 000 {name}: zero input, beta_1(0) = {b1:g} deg, '
                     f'beta_2(0) = {b2:g} deg')
        fig.tight_layout()
        path = out / f'paper000_{name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: writes the PNGs, prints one line per figure of merit and a JSON line."""
    parser = argparse.ArgumentParser(prog='reproduce_000', description=__doc__.split('\n')[0])
    parser.add_argument('--config', type=Path, default=DEFAULT_CONFIG)
    parser.add_argument('--out', type=Path, default=Path('out/reproduce_000'))
    parser.add_argument('--short', action='store_true', help='4 s instead of 20 s (tests)')
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = reproduce(args.config, 4.0 if args.short else 20.0)
    paths = plot(runs, args.out)
    figures = summary(runs)
    for key, v in figures.items():
        period = f"{v['period_s']:.4f} s" if v['period_s'] else 'n/a'
        ratio = (f"{v['amplitude_ratio_per_cycle']:.4f}" if v['amplitude_ratio_per_cycle']
                 else 'n/a')
        print(f'{key}: period {period}, amplitude ratio per cycle {ratio}, '
              f"amplitude {v['amplitude_deg']:.1f} deg")
    for path in paths:
        print(f'wrote {path}')
    print(json.dumps({'figures': figures, 'png': [str(p) for p in paths]}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
