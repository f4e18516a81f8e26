"""foxglove_layout: the Foxglove layout of the live view (angles, command, mode, diagnostics,
3-D), written with foxglove-sdk's layout types.

    python -m rotpend_ros.tools.foxglove_layout --out foxglove/rotpend_layout.json

The checked-in file (installed to share/rotpend_ros/foxglove/) is this output; a test fails
when they differ.  One layout fits every rig: the live node names its channels relative to the
rig's namespace, and a plot series of a joint a rig lacks (position[2]) stays empty.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Sequence

import foxglove.layouts as fl

#: the channels of nodes/live_node.py (relative to the rig)
JOINT_STATES, MOTOR_COMMAND, MODE = '/joint_states', '/motor_command', '/controller/mode'
DIAGNOSTICS, ROBOT_DESCRIPTION, TF = '/diagnostics', '/robot_description', '/tf'
#: joint_states' order: arm, pendulum (pendulum1, pendulum2 on the double rigs)
JOINT_LABELS = ('arm', 'pendulum / pendulum1', 'pendulum2')
#: the seconds of history the plots show
WINDOW_S = 10.0


def _plot(title: str, series: list[tuple[str, str]], unit: str) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=value, label=label) for value, label in series],
        following_view_width=WINDOW_S, show_legend=True, y_axis_label=unit))


def layout() -> fl.Layout:
    """The live view's layout: 3-D beside the angle, rate and command plots, then the mode
    and the diagnostics."""
    three_d = fl.ThreeDeePanel(title='rig (URDF + /tf)', config=fl.ThreeDeeConfig(
        follow_tf='base_link',
        layers={'urdf': fl.BaseRendererUrdfLayerSettings(
            layer_id='foxglove.Urdf', label='rig', source_type='topic',
            topic=ROBOT_DESCRIPTION)},
        topics={TF: fl.BaseRendererBaseSettings(visible=True)}))
    angles = _plot('joint angles (rad)', [(f'{JOINT_STATES}.position[{k}]', label)
                                          for k, label in enumerate(JOINT_LABELS)], 'rad')
    rates = _plot('joint rates (rad/s)', [(f'{JOINT_STATES}.velocity[{k}]', label)
                                          for k, label in enumerate(JOINT_LABELS)], 'rad/s')
    command = _plot('motor_command (V)', [(f'{MOTOR_COMMAND}.data', 'command')], 'V')
    mode = fl.StateTransitionsPanel(title='controller mode', config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f'{MODE}.data', label='mode')]))
    diagnostics = fl.DiagnosticsSummaryPanel(config=fl.DiagnosticsSummaryConfig(
        topic_to_render=DIAGNOSTICS))

    def split(direction: str, *items: tuple[float, object]) -> fl.SplitContainer:
        return fl.SplitContainer(direction=direction, items=[
            fl.SplitItem(proportion=p, content=c) for p, c in items])
    return fl.Layout(content=split(
        'column',
        (3.0, split('row', (1.0, three_d),
                    (1.0, split('column', (1.0, angles), (1.0, rates), (1.0, command))))),
        (2.0, split('row', (1.0, mode), (1.0, diagnostics)))))


def layout_json() -> str:
    """The layout as the JSON text Foxglove imports (indented, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the layout to --out (default stdout)."""
    parser = argparse.ArgumentParser(prog='foxglove_layout',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('--out', type=Path, help='output file (default: stdout)')
    args = parser.parse_args(argv)
    if args.out is None:
        print(layout_json(), end='')
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(layout_json(), encoding='utf-8')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
