"""What launch/*.launch.py share, without importing launch (not on PyPI; tested here).

A launch argument is text; the node parameter it sets has the schema's type.  An empty
argument leaves the params file's value alone.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import yaml

from rotpend_ros.core.config import read_params_file, schema_for
from rotpend_ros.core.schema import ConfigError


def rig_config(share: str | Path, rig: str, config: str = '') -> str:
    """The params file a launch names: ``config`` if given, else share/config/<rig>.yaml.

    Raises
    ------
    ConfigError
        The file does not exist (naming the launch argument that chose it).
    """
    path = Path(config) if config else Path(share) / 'config' / f'{rig}.yaml'
    if not path.is_file():
        argument = 'config' if config else 'rig'
        shipped = sorted(p.stem for p in (Path(share) / 'config').glob('*.yaml'))
        raise ConfigError(f'launch argument {argument!r}: no params file {path}'
                          + ('' if config else f' (rigs: {", ".join(shipped)})'))
    return str(path)


def _typed(text: str, default: Any) -> Any:
    """``text`` as the type of ``default``; left as text when it is not one (check names it)."""
    if isinstance(default, str):
        return text
    if isinstance(default, (bool, list)):
        try:
            return yaml.safe_load(text)  # true/false, [1.0, 2.0]: what ros2 param set reads
        except yaml.YAMLError:
            return text
    try:  # float(), not YAML: PyYAML reads '1e9' as a string
        return int(text) if isinstance(default, int) else float(text)
    except ValueError:
        return text


def parameter_overrides(config: str | Path, arguments: Mapping[str, str],
                        mapping: Mapping[str, str]) -> dict[str, Any]:
    """Node parameters from launch arguments.

    Parameters
    ----------
    config : path
        The rig's params file (its plant and actuator types decide the schema).
    arguments : mapping
        Launch argument name -> text as given (``''``: not given).
    mapping : mapping
        Launch argument name -> schema key it sets (e.g. ``'rate': 'timing.sample_rate_hz'``).

    Raises
    ------
    ConfigError
        A value the schema rejects, naming the launch argument and the key.
    """
    specs = {s.name: s for s in schema_for(read_params_file(config))}
    out: dict[str, Any] = {}
    for argument, key in mapping.items():
        text = arguments.get(argument, '')
        if text == '':
            continue
        spec = specs[key]
        try:
            out[key] = spec.check(_typed(text, spec.default))
        except ConfigError as err:
            raise ConfigError(f'launch argument {argument!r}: {err}') from None
    return out
