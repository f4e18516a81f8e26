"""identify: fit a rig's parameters to recorded experiments and write a YAML every node loads.

    ros2 run rotpend_ros identify --config base.yaml decay.mcap chirp.mcap sweep.mcap \\
        --validate prbs.mcap --measured plant.m2=0.127 --measured plant.l21=0.156 \\
        --out rig.yaml --plot rig_fit.png

The recordings come from ``excite --record`` (simulator_node or driver_node). The fit is the
core's (rotpend_ros/core/identification): least squares on the equations of motion written
linear in the plant's base parameters, velocities and accelerations from zero-phase filtering.
It prints what was fitted (with 95 % intervals), what was held at the base config's values and
why, and the fit on the held-out runs (NRMSE, VAF per joint: a simulation of the identified
model driven by the recorded command), writes the YAML (the base config with the fitted values
replaced, each commented with its interval and recordings) and a PNG of recorded vs simulated
angles. Any problem with the input is one message and exit code 1, and no YAML is written.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.fit import identify, IdentificationResult
from rotpend_ros.core.identification.recording import trajectories_from_recording
from rotpend_ros.core.identification.recorded import IdentificationError, Trajectory
from rotpend_ros.core.identification.validation import (identified_config, replay,
                                                        validate)
from rotpend_ros.core.identification.writer import write_identified
from rotpend_ros.core.schema import ConfigError


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options."""
    ap = argparse.ArgumentParser(prog='identify', description=__doc__.splitlines()[0])
    ap.add_argument('recordings', nargs='+', type=Path, help='MCAP files from excite --record')
    ap.add_argument('--config', type=Path, required=True, help='the base YAML (plant type, '
                    'held values)')
    ap.add_argument('--out', type=Path, required=True, help='identified YAML to write')
    ap.add_argument('--validate', type=Path, action='append', default=[],
                    help='held-out recording (repeatable): fit measures, not fitted on')
    ap.add_argument('--measured', action='append', default=[], metavar='KEY=VALUE',
                    help='a measured value (the scale anchor: plant.m2 and plant.l21 by '
                    'default), e.g. plant.m2=0.127')
    ap.add_argument('--anchor', choices=('pendulum', 'gain'), default='pendulum',
                    help="what fixes the scale: the pendulum's static moment (m2, l21) or "
                    'the drive gain K_T K_A (Furuta)')
    ap.add_argument('--fit-gain', choices=('k_a', 'k_t'), default='k_a',
                    help='which half of K_T K_A is fitted (the other is held)')
    ap.add_argument('--namespace', help='the rig in recordings that hold several (/rig1)')
    ap.add_argument('--plot', type=Path, help='PNG of recorded vs simulated angles')
    a = ap.parse_args(argv)
    try:
        a.measured = {k: float(v) for k, v in (m.split('=', 1) for m in a.measured)}
    except ValueError:
        ap.error(f'--measured takes KEY=VALUE with a number, got {a.measured}')
    return a


def load(paths: Sequence[Path], cfg: RigConfig, namespace: str | None) -> list[Trajectory]:
    """Every recording as a trajectory of the configured plant."""
    delay = cfg.timing().command_delay_samples
    names = cfg.plant().joint_names
    return [segment for p in paths
            for segment in trajectories_from_recording(p, names, delay, namespace)]


def plot(cfg: RigConfig, result: IdentificationResult, runs: Sequence[Trajectory],
         out: Path) -> None:
    """Recorded vs simulated (base and identified model) angles, one column per run."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    models = {'base config': cfg.rig(), 'identified': identified_config(cfg, result).rig()}
    n = len(cfg.plant().joint_names)
    fig, axes = plt.subplots(n, len(runs), figsize=(4.5 * len(runs), 2.6 * n), squeeze=False,
                             sharex='col')
    substeps = cfg.timing().substeps
    for c, traj in enumerate(runs):
        traj = traj.reordered(cfg.plant().joint_names)
        for label, rig in models.items():
            # Restarted from the record every 2 s: open-loop stiction drift would hide the fit.
            t, q = replay(rig, traj, substeps, horizon=2.0)
            for j in range(n):
                axes[j][c].plot(t - traj.t[0], np.degrees(q[:, j]), lw=0.8, label=label)
        for j, name in enumerate(cfg.plant().joint_names):
            ax = axes[j][c]
            ax.plot(traj.t - traj.t[0], np.degrees(traj.q[:, j]), 'k', lw=0.6, alpha=0.6,
                    label='recorded')
            ax.set_ylabel(f'{name} (deg)')
        axes[0][c].set_title(traj.source, fontsize=9)
        axes[-1][c].set_xlabel('t (s)')
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros identify): 0 with the YAML written, else 1."""
    opts = parse(argv)
    try:
        cfg = RigConfig.from_file(str(opts.config))
        runs = load(opts.recordings, cfg, opts.namespace)
        held_out = load(opts.validate, cfg, opts.namespace)
        result = identify(cfg, runs, anchor=opts.anchor, measured=opts.measured,
                          fit_gain=opts.fit_gain)
        if held_out:
            validate(cfg, result, held_out, horizon=2.0)
        written = write_identified(opts.config, result, opts.out)
    except (IdentificationError, ConfigError, OSError) as err:
        print(f'identify: {err}; no YAML written', file=sys.stderr)
        return 1
    print(result.summary())
    print(f'identify: wrote {opts.out} ({written.plant_type}, from '
          f'{", ".join(p.name for p in opts.recordings)})')
    if opts.plot is not None:
        plot(cfg, result, runs + held_out, opts.plot)
        print(f'identify: plot {opts.plot}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
