"""Reproduce paper 002's control-strength analysis: the K_u2(th1, th2) surface (Figs. 6, 7) and
the extremum locations of eqs 9-14, checked numerically.

    reproduce_002 [--config config/double_serial.yaml] [--out out/reproduce_002] [--short]

K_u2 = k1 k4 cos th1 cos(th1 - th2) - k2 k3 cos th2 (eq 3, from the plant) is evaluated on
[-2 pi, 2 pi]^2 for three parameter sets: the config's (2 k2 k3 - k1 k4 > 0, as for any uniform
inner rod), one with a heavy short-centred inner rod (< 0) and one tuned to the degenerate case
(= 0).  For each, the grid extremum is refined with scipy and compared with the paper's values
and locations; in the degenerate case the minimum lies on th1 = (n + 1/2) pi + th2/2 (ERRATA),
not on eq 12's th1 = n pi + th2/2, where K_u2 is in fact maximal.  Eq 15 is compared with
K K_u2: equal for uniform rods with L1 = 2 l1 (the config's), not otherwise (ERRATA).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import minimize

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.plants.double_serial import DoubleSerialParams, DoubleSerialPlant
from rotpend_ros.ros.paths import config_file
from rotpend_ros.plotting import plt

DEFAULT_CONFIG = config_file('double_serial.yaml')
SPAN = 2.0 * math.pi
# Location predicates: residual (rad) of a point from the predicted set, per case and extremum.
Predicate = Callable[[float, float], float]


def residual(angle: float, period: float, offset: float = 0.0) -> float:
    """Distance (rad) of ``angle`` from the lattice offset + n period."""
    return abs((angle - offset + period / 2.0) % period - period / 2.0)


def parameter_sets(base: DoubleSerialParams) -> dict[str, DoubleSerialParams]:
    """The config's set and two variants giving each sign of 2 k2 k3 - k1 k4.

    2 k2 k3 - k1 k4 = m2 l2 L0 (2 J1 + 2 m1 l1^2 - m1 l1 L1 + (m2 + mb) L1^2): negative needs
    a heavy inner rod with its centre of mass near the joint and a light outer rod.
    """
    heavy = dataclasses.replace(base, m1=1.0, l1=base.link1 / 4.0, j1=0.0, m2=0.05, mb=0.0)
    j1_zero = -(2 * heavy.m1 * heavy.l1 ** 2 - heavy.m1 * heavy.l1 * heavy.link1
                + (heavy.m2 + heavy.mb) * heavy.link1 ** 2) / 2.0
    return {'config': base, 'negative': heavy,
            'degenerate': dataclasses.replace(heavy, j1=j1_zero)}


def on_lattice(th1_offset: float, th2_offset: float | None) -> Predicate:
    """Predicate of th1 = offset + n pi and (unless None) th2 = offset + 2 n pi."""
    def check(a: float, b: float) -> float:
        r = residual(a, math.pi, th1_offset)
        return r if th2_offset is None else max(r, residual(b, SPAN, th2_offset))
    return check


def on_line(offset: float) -> Predicate:
    """Predicate of the line family th1 = offset + n pi + th2 / 2 (degenerate case)."""
    return lambda a, b: residual(a - b / 2.0, math.pi, offset)


def predictions(plant: DoubleSerialPlant) -> dict:
    """Paper 002's extremum values and location predicates for this plant's sign case."""
    k1k4, k2k3 = plant.k1 * plant.k4, plant.k2 * plant.k3
    s = 2.0 * k2k3 - k1k4
    half_pi = math.pi / 2.0
    if abs(s) < 1e-9 * k1k4:
        return {'case': '2k2k3 - k1k4 = 0',
                'max': (k2k3, 'eq 7 (= k1k4/2 = k2k3)', on_line(0.0)),
                'min': (-k2k3, 'eq 12, location as corrected in ERRATA', on_line(half_pi))}
    if s > 0:
        return {'case': '2k2k3 - k1k4 > 0',
                'max': (k2k3, 'eq 10', on_lattice(half_pi, math.pi)),
                'min': (-k2k3, 'eq 13', on_lattice(half_pi, 0.0))}
    return {'case': '2k2k3 - k1k4 < 0',
            'max': (k1k4 - k2k3, 'eq 9', on_lattice(0.0, 0.0)),
            'min': (k2k3 - k1k4, 'eq 14', on_lattice(0.0, math.pi))}


def eq15(p: DoubleSerialParams, th1: Array, th2: Array) -> Array:
    """Paper 002 eq 15 as printed (claimed to be K_u2; ERRATA: it is K K_u2, uniform rods)."""
    c = np.cos(th1) * np.cos(th1 - th2)
    top = 2 * p.m1 * (c - 2.0 / 3.0 * np.cos(th2)) + 4 * (p.m2 + p.mb) * (c - np.cos(th2))
    bottom = (16.0 / 9.0 * p.m1 + 4 * p.m2 * (1.0 / 3.0 + np.sin(th1 - th2) ** 2)
              + 16.0 / 3.0 * p.mb)
    return top / bottom * p.l0 / p.l2


def check_eq15(plant: DoubleSerialPlant, points: int) -> dict:
    """Largest relative gap between eq 15 and K K_u2 on the grid, and whether the rods are
    uniform with L1 = 2 l1 (the only case where eq 15 holds)."""
    p = plant.params
    th1, th2, _ = surface(plant, points)
    k_u2, k = plant.control_strength(th1, th2)
    exact = k * k_u2
    gap = float(np.max(np.abs(eq15(p, th1, th2) - exact)) / np.max(np.abs(exact)))
    uniform = (math.isclose(p.j1, p.m1 * p.link1 ** 2 / 12.0, rel_tol=1e-9)
               and math.isclose(p.link1, 2.0 * p.l1, rel_tol=1e-9)
               and math.isclose(p.j2, p.m2 * p.l2 ** 2 / 3.0, rel_tol=1e-9))
    return {'uniform_rods': uniform, 'relative_gap_to_K_Ku2': gap}


def surface(plant: DoubleSerialPlant, points: int) -> tuple[Array, Array, Array]:
    """Grid over [-2 pi, 2 pi]^2 and K_u2 on it (rows th2, columns th1)."""
    th = np.linspace(-SPAN, SPAN, points)
    th1, th2 = np.meshgrid(th, th)
    return th1, th2, plant.control_strength(th1, th2)[0]


def check_extrema(plant: DoubleSerialPlant, points: int) -> dict:
    """Numerical extrema against the paper: values, refined locations, and every near-extremal
    grid point lying on the predicted set."""
    th1, th2, k_u2 = surface(plant, points)
    pred = predictions(plant)
    spacing = 2 * SPAN / (points - 1)
    scale = float(np.abs(k_u2).max())
    out = {'case': pred['case'], '2k2k3-k1k4': 2 * plant.k2 * plant.k3 - plant.k1 * plant.k4}
    for kind, sign in (('max', -1.0), ('min', 1.0)):
        value, source, on_set = pred[kind]
        i = int(np.argmin(sign * k_u2))
        start = np.array([th1.flat[i], th2.flat[i]])
        refined = minimize(lambda v: sign * float(plant.control_strength(v[0], v[1])[0]),
                           start, method='Nelder-Mead',
                           options={'xatol': 1e-10, 'fatol': 1e-14 * scale})
        # Grid points within what a smooth extremum varies over about one grid spacing: they
        # must all sit within a few spacings of the predicted set (no extremum elsewhere).
        near = np.abs(k_u2 - value) < scale * spacing ** 2
        worst = max(on_set(a, b) for a, b in zip(th1[near], th2[near])) if near.any() else None
        out[kind] = {'paper': value, 'source': source, 'numerical': sign * float(refined.fun),
                     'location': [float(v) for v in refined.x],
                     'location_residual': on_set(*refined.x),
                     'grid_points_near': int(near.sum()),
                     'grid_worst_residual': worst, 'grid_spacing': spacing}
    if 'ERRATA' in pred['min'][1]:
        # Eq 12 as printed: th1 = n pi + th2/2.  K_u2 there equals the maximum, not the minimum.
        th2_line = np.linspace(-SPAN, SPAN, 50)
        on_line = plant.control_strength(th2_line / 2.0, th2_line)[0]
        out['eq12_printed_line_k_u2'] = float(on_line.min())
    return out


def plot_surface(th1: Array, th2: Array, k_u2: Array, out: Path) -> list[Path]:
    """Fig. 6 (perspective) and Fig. 7 (left and right views) as PNGs."""
    paths = []
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection='3d')
    ax.plot_surface(th1, th2, k_u2, cmap='coolwarm', linewidth=0, antialiased=True)
    ax.set_xlabel('theta1 (rad)')
    ax.set_ylabel('theta2 (rad)')
    ax.set_zlabel('K_u2')
    ax.set_title('Paper 002 Fig. 6: K_u2(theta1, theta2)')
    paths.append(out / 'paper002_fig6_surface.png')
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig = plt.figure(figsize=(12, 5))
    for n, (azim, title) in enumerate(((0.0, 'left view (K_u2 vs theta2)'),
                                       (-90.0, 'right view (K_u2 vs theta1)'))):
        ax = fig.add_subplot(1, 2, n + 1, projection='3d')
        ax.plot_surface(th1, th2, k_u2, cmap='coolwarm', linewidth=0)
        ax.view_init(elev=0.0, azim=azim)
        ax.set_xlabel('theta1 (rad)')
        ax.set_ylabel('theta2 (rad)')
        ax.set_title(title)
    fig.suptitle('Paper 002 Fig. 7')
    paths.append(out / 'paper002_fig7_views.png')
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def plot_cases(plants: dict[str, DoubleSerialPlant], points: int, out: Path) -> Path:
    """Contour maps of the three sign cases with the numerical extrema marked."""
    fig, axes = plt.subplots(1, len(plants), figsize=(15, 4.5))
    for ax, (name, plant) in zip(axes, plants.items()):
        th1, th2, k_u2 = surface(plant, points)
        ax.contourf(th1, th2, k_u2, 30, cmap='coolwarm')
        hi, lo = k_u2 >= k_u2.max() - 1e-3 * abs(k_u2).max(), \
            k_u2 <= k_u2.min() + 1e-3 * abs(k_u2).max()
        ax.plot(th1[hi], th2[hi], 'k^', ms=3, label='max')
        ax.plot(th1[lo], th2[lo], 'wv', ms=3, label='min')
        ax.set_title(f'{name}: {predictions(plant)["case"]}')
        ax.set_xlabel('theta1 (rad)')
        ax.set_ylabel('theta2 (rad)')
        ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    path = out / 'paper002_extrema_cases.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: writes the PNGs, prints the extremum check and a JSON line."""
    parser = argparse.ArgumentParser(prog='reproduce_002', description=__doc__.split('\n')[0])
    parser.add_argument('--config', type=Path, default=DEFAULT_CONFIG)
    parser.add_argument('--out', type=Path, default=Path('out/reproduce_002'))
    parser.add_argument('--short', action='store_true', help='coarse grid (tests)')
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    points = 161 if args.short else 801
    base = RigConfig.from_file(args.config).plant().params
    plants = {name: DoubleSerialPlant(p) for name, p in parameter_sets(base).items()}
    paths = plot_surface(*surface(plants['config'], points), args.out)
    paths.append(plot_cases(plants, points, args.out))
    checks = {name: check_extrema(plant, points) for name, plant in plants.items()}
    for name, plant in plants.items():
        checks[name]['eq15'] = check_eq15(plant, points)
    for name, c in checks.items():
        print(f"{name}: {c['case']} ({c['2k2k3-k1k4']:.3e})")
        for kind in ('max', 'min'):
            e = c[kind]
            print(f"  {kind} K_u2: paper {e['paper']:.6e} ({e['source']}), numerical "
                  f"{e['numerical']:.6e} at theta = ({e['location'][0]:.4f}, "
                  f"{e['location'][1]:.4f}) rad, off the predicted set by "
                  f"{e['location_residual']:.1e} rad; {e['grid_points_near']} grid points "
                  f"near it, worst {e['grid_worst_residual']:.3f} rad")
        e15 = c['eq15']
        print(f"  eq 15 vs K K_u2: largest relative gap {e15['relative_gap_to_K_Ku2']:.1e} "
              f"(uniform rods, L1 = 2 l1: {e15['uniform_rods']})")
        if 'eq12_printed_line_k_u2' in c:
            print(f"  on eq 12's printed line th1 = n pi + th2/2, K_u2 = "
                  f"{c['eq12_printed_line_k_u2']:.6e} (the maximum, not the minimum)")
    for path in paths:
        print(f'wrote {path}')
    print(json.dumps({'checks': checks, 'png': [str(p) for p in paths]}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
