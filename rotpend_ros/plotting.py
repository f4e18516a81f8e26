"""Plots of runs (matplotlib, headless Agg backend)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)

MODE_LEVEL = {'idle': 0, 'swing_up': 1, 'balance': 2, 'fault': 3}


def run_figure(size: tuple[float, float] = (9, 7.5)) -> tuple[Any, Any]:
    """The three axes of a run (angles, command, mode) sharing time."""
    return plt.subplots(3, 1, sharex=True, figsize=size,
                        gridspec_kw={'height_ratios': [3, 2, 1]})


def finish_run_figure(fig: Any, axes: Any, path: Path, title: str) -> Path:
    """Labels, grid and title of a run's figure, written to ``path`` (PNG) and closed."""
    axes[0].set_ylabel('angle (deg)')
    axes[1].set_ylabel('command (V)')
    axes[2].set_yticks(list(MODE_LEVEL.values()), list(MODE_LEVEL.keys()))
    axes[2].set_xlabel('time (s)')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_run(path: str | Path, t: np.ndarray, positions: np.ndarray, volts: np.ndarray,
             modes: Sequence[str], joint_names: Sequence[str], title: str = '',
             command_t: np.ndarray | None = None, mode_t: np.ndarray | None = None) -> Path:
    """Angles (deg), command (V) and mode against time (s), written to a PNG at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = run_figure()
    for j, name in enumerate(joint_names):
        axes[0].plot(t, np.degrees(positions[:, j]), label=name, lw=1.0)
    axes[0].legend(loc='upper right')
    axes[1].plot(t if command_t is None else command_t, volts, lw=0.8, color='tab:red')
    levels = [MODE_LEVEL.get(str(m), -1) for m in modes]
    axes[2].step(t if mode_t is None else mode_t, levels, where='post', color='tab:green')
    return finish_run_figure(fig, axes, path, title)
