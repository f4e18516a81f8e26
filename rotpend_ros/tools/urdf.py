"""urdf: the robot description (URDF) of a rig, generated from its params file.

    ros2 run rotpend_ros urdf --config config/furuta.yaml [--out furuta.urdf] [--ros2-control]
    urdf --all-rigs --out-dir urdf/     (refresh the checked-in descriptions)

Without ``--out`` the URDF goes to stdout (``robot_description:="$(ros2 run rotpend_ros urdf
--config F)"``).  Notes about what the URDF cannot express go to stderr.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import yaml

from rotpend_ros.core.config import RigConfig, ros2_control_for, urdf_description
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.model.urdf import to_xml
from rotpend_ros.ros.paths import config_file

#: the rigs whose URDFs are checked in under urdf/ and installed to share/rotpend_ros/urdf
RIGS = ('furuta', 'double_parallel', 'double_serial')


def generate(config: Path, source: str | None = None, ros2_control: bool = False
             ) -> tuple[str, list[str]]:
    """URDF text and notes for the params file ``config`` (with the topic-based
    ``<ros2_control>`` element if asked)."""
    cfg = RigConfig.from_file(config)
    description = urdf_description(cfg)
    block = ros2_control_for(cfg) if ros2_control else None
    return to_xml(description, source or f'config/{config.name}', block), description.notes


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (1 for a bad config or an unwritable file)."""
    parser = argparse.ArgumentParser(prog='urdf', description=__doc__.split('\n')[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--config', type=Path, help='rig params file (YAML)')
    group.add_argument('--all-rigs', action='store_true',
                       help='write ' + ', '.join(f'{r}.urdf' for r in RIGS) + ' to --out-dir')
    parser.add_argument('--out', type=Path, help='output file (default: stdout)')
    parser.add_argument('--out-dir', type=Path, default=Path('urdf'),
                        help='--all-rigs: output directory (default: urdf)')
    parser.add_argument('--ros2-control', action='store_true',
                        help='append the <ros2_control> element of the topic-based system '
                             '(README: ros2_control)')
    args = parser.parse_args(argv)
    jobs = ([(config_file(f'{rig}.yaml'), args.out_dir / f'{rig}.urdf') for rig in RIGS]
            if args.all_rigs else [(args.config, args.out)])
    for config, out in jobs:
        try:
            text, notes = generate(config, ros2_control=args.ros2_control)
            if out is None:
                sys.stdout.write(text)
            else:
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(text, encoding='utf-8')
        except (ConfigError, OSError, yaml.YAMLError) as err:
            print(f'urdf: {err}', file=sys.stderr)
            return 1
        for note in notes:
            print(f'urdf: note: {note}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
