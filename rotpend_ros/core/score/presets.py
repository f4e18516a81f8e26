"""The named controllers: config/controllers/<name>.yaml, flat config overrides a node also
takes as a params file beside its rig's; the name is the file's stem."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

from rotpend_ros.core.config import read_params_file, RigConfig
from rotpend_ros.core.score.errors import ScoreError, unknown

#: the rig's YAML as it stands (any rig: the double rigs' only entry)
CONFIGURED = 'configured'
#: what a preset's name may be: an identifier a shell takes as it is
IDENTIFIER = re.compile(r'[a-z][a-z0-9_]*')


def read_presets(directory: str | Path) -> dict[str, dict[str, Any]]:
    """The named controllers: ``<directory>/<name>.yaml`` as flat config overrides, and
    :data:`CONFIGURED` (none).

    Raises
    ------
    ScoreError
        The directory holds no preset, or a file's name is not an identifier
        (:data:`IDENTIFIER`).
    ConfigError
        A preset names an unknown key or an invalid value.
    """
    paths = sorted(Path(directory).glob('*.yaml'))
    if not paths:
        raise ScoreError(f'no controller presets (*.yaml) in {directory}')
    bad = [p.name for p in paths if not IDENTIFIER.fullmatch(p.stem)]
    if bad:
        raise ScoreError(f'controller preset {bad[0]!r} in {directory}: a name is lower-case '
                         'letters, digits and _, starting with a letter')
    presets = {path.stem: read_params_file(path) for path in paths}
    presets[CONFIGURED] = {}
    return presets


def _state_size(values: Mapping[str, Any]) -> int:
    """Length of the rig's state vector (two per joint)."""
    return 2 * len(RigConfig(dict(values)).plant().joint_names)


def check_controller(name: str, overrides: Mapping[str, Any],
                     values: Mapping[str, Any]) -> None:
    """ScoreError for a preset whose state weights do not fit the rig of ``values``."""
    weights = overrides.get('controller.q_weights')
    states = _state_size(values)
    if weights is not None and len(weights) != states:
        raise ScoreError(f'controller {name!r} weighs {len(weights)} states; the '
                         f'{values["plant.type"]} rig has {states}: choose {CONFIGURED} or a '
                         'preset written for it')


def default_controllers(presets: Mapping[str, Mapping[str, Any]],
                        values: Mapping[str, Any]) -> list[str]:
    """The controllers a benchmark of the rig of ``values`` runs unless named: every preset
    written for its state size, else :data:`CONFIGURED`."""
    states = _state_size(values)
    fitting = [name for name, o in presets.items() if name != CONFIGURED
               and len(o.get('controller.q_weights', ())) == states]
    return fitting or [CONFIGURED]


def controller_overrides(name: str, presets: Mapping[str, Mapping[str, Any]]
                         ) -> dict[str, Any]:
    """Config overrides of the named controller.

    Raises
    ------
    ScoreError
        ``name`` is not a preset (the message names the closest).
    """
    if name not in presets:
        raise unknown('controller', name, sorted(presets))
    return dict(presets[name])
