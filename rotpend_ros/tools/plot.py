"""`ros2 run rotpend_ros plot run.mcap [more.mcap ...] --out run.png`: plot recorded runs.

The demo's panels (angles, command, mode against time) from MCAP recordings; several files are
overlaid on the same axes (a simulation against a recording), each from its own start or
aligned on the controller's first swing-up.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from rotpend_ros.core.topics import JOINT_STATES
from rotpend_ros.core.messages.bag import BagError, Run, read_run
from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.plotting import finish_run_figure, MODE_LEVEL, run_figure


@dataclass
class Trace:
    """One run on the plot's time axis (s, from the run's start or alignment instant)."""

    label: str
    t: np.ndarray
    positions: np.ndarray       # N x n, rad (pendulums wrapped to +-pi)
    names: list[str]
    command_t: np.ndarray
    volts: np.ndarray
    mode_t: np.ndarray
    modes: list[str]


def trace(run: Run, label: str, align: str = 'start') -> Trace:
    """Sample times from header stamps; commands and modes placed on them by receive time.

    Raises
    ------
    BagError
        ``align='swing_up'`` and the run never entered swing-up.
    """
    js = run.joint_states
    t = js.time_s()
    # Commands and modes carry no stamp: map receive times onto the sample time axis.
    order = np.argsort(js.receive_s, kind='stable')
    rx, ts = js.receive_s[order], t[order]
    command_t = np.interp(run.motor_command.receive_s, rx, ts)
    mode_t = np.interp(run.mode.receive_s, rx, ts)
    t0 = 0.0
    if align == 'swing_up':
        starts = [mt for mt, m in zip(mode_t, run.mode.text) if m == 'swing_up']
        if not starts:
            raise BagError(f'{run.path}: never in swing_up, cannot align on it')
        t0 = starts[0]
    positions = js.position.copy()
    # Pendulums wrapped to +-180 deg: the continuous topic angle is unreadable after a few
    # swings over the top (as the demo's plot).
    positions[:, 1:] = wrap_angle(positions[:, 1:])
    return Trace(label, t - t0, positions, list(js.names), command_t - t0,
                 run.motor_command.volts, mode_t - t0, list(run.mode.text))


def plot_traces(path: str | Path, traces: Sequence[Trace], title: str = '') -> Path:
    """Angles (deg), command (V) and mode of every trace on shared axes, to a PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = run_figure((10, 8))
    styles = ['-', '--', ':', '-.']
    for k, tr in enumerate(traces):
        ls = styles[k % len(styles)]
        prefix = f'{tr.label}: ' if len(traces) > 1 else ''
        for j, name in enumerate(tr.names):
            axes[0].plot(tr.t, np.degrees(tr.positions[:, j]), ls, lw=1.0,
                         color=f'C{j}', label=prefix + name)
        axes[1].plot(tr.command_t, tr.volts, ls, lw=0.8, color=f'C{3 + k}', label=tr.label)
        if len(tr.mode_t):
            levels = [MODE_LEVEL.get(m, -1) for m in tr.modes]
            # Hold the last mode to the end of the run.
            axes[2].step(np.append(tr.mode_t, tr.t[-1]), levels + levels[-1:], ls,
                         where='post', color=f'C{3 + k}', label=tr.label)
    axes[0].legend(loc='upper right', fontsize='small')
    if len(traces) > 1:
        axes[1].legend(loc='upper right', fontsize='small')
    return finish_run_figure(fig, axes, path, title)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: exit 1 with a message naming the file for a bad recording."""
    ap = argparse.ArgumentParser(prog='plot', description=__doc__.splitlines()[0])
    ap.add_argument('files', nargs='+', type=Path, help='MCAP recordings')
    ap.add_argument('--out', type=Path, required=True, help='PNG to write')
    ap.add_argument('--align', choices=['start', 'swing_up'], default='start',
                    help='time zero: first sample of each run, or its first swing_up')
    ap.add_argument('--namespace', help='the rig, when a file holds several')
    ap.add_argument('--title', default='')
    a = ap.parse_args(argv)
    try:
        traces = [trace(read_run(f, require=(JOINT_STATES,), namespace=a.namespace),
                        f.stem, a.align) for f in a.files]
    except BagError as err:
        print(f'plot: {err}', file=sys.stderr)
        return 1
    plot_traces(a.out, traces, a.title or ', '.join(f.name for f in a.files))
    print(f'plot: wrote {a.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
