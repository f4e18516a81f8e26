"""What launch/*.launch.py share, without importing launch (not on PyPI; tested here).

A launch argument is text; the node parameter it sets has the schema's type.  An empty
argument leaves the params file's value alone.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from rotpend_ros.core.config import read_params_files, schema_for
from rotpend_ros.core.schema import ConfigError


#: a hardware file is config/<rig>_rig.yaml: what the real rig adds (its driver section),
#: layered on config/<rig>.yaml
HARDWARE_SUFFIX = '_rig'


def _shipped(share: str | Path) -> tuple[list[str], list[str]]:
    """The shipped rigs and hardware files (stems) of share/config."""
    stems = sorted(p.stem for p in (Path(share) / 'config').glob('*.yaml'))
    return ([s for s in stems if not s.endswith(HARDWARE_SUFFIX)],
            [s for s in stems if s.endswith(HARDWARE_SUFFIX)])


def rig_config(share: str | Path, rig: str, config: str = '') -> str:
    """The params file a launch names: ``config`` if given, else share/config/<rig>.yaml.

    Raises
    ------
    ConfigError
        The file does not exist, or ``rig`` names a hardware file (<rig>_rig, which only adds
        to a rig's file), naming the launch argument that chose it.
    """
    path = Path(config) if config else Path(share) / 'config' / f'{rig}.yaml'
    rigs, hardware = _shipped(share)
    if not config and rig.endswith(HARDWARE_SUFFIX) and path.is_file():
        base = rig[:-len(HARDWARE_SUFFIX)]
        raise ConfigError(f"launch argument 'rig': {path} is a hardware file (what the real rig "
                          f'adds, no plant): give rig:={base} (hardware.launch.py layers '
                          f'config/{rig}.yaml on config/{base}.yaml)')
    if not path.is_file():
        argument = 'config' if config else 'rig'
        raise ConfigError(f'launch argument {argument!r}: no params file {path}'
                          + ('' if config else f' (rigs: {", ".join(rigs)}; hardware files, '
                             f'layered on them: {", ".join(hardware)})'))
    return str(path)


def hardware_config(share: str | Path, rig: str, hardware: str = '') -> str:
    """The hardware file a launch layers on the rig's file: ``hardware`` if given, else
    share/config/<rig>_rig.yaml.

    Raises
    ------
    ConfigError
        The file does not exist (naming the launch argument ``hardware``, and ``rig`` when
        it chose the file).
    """
    if hardware:
        path = Path(hardware)
        if not path.is_file():
            raise ConfigError(f"launch argument 'hardware': no params file {path}")
        return str(path)
    path = Path(share) / 'config' / f'{rig}{HARDWARE_SUFFIX}.yaml'
    if not path.is_file():
        _, shipped = _shipped(share)
        raise ConfigError(f"launch argument 'hardware': not given, and rig {rig!r} has no "
                          f'hardware file {path} (shipped: {", ".join(shipped) or "none"}); '
                          'give hardware:=<params file with the driver section>')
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


def parameter_overrides(config: str | Path | Sequence[str | Path], arguments: Mapping[str, str],
                        mapping: Mapping[str, str]) -> dict[str, Any]:
    """Node parameters from launch arguments.

    Parameters
    ----------
    config : path or paths
        The rig's params file, or the files layered in order (rig, hardware): their plant
        and actuator types decide the schema.
    arguments : mapping
        Launch argument name -> text as given (``''``: not given).
    mapping : mapping
        Launch argument name -> schema key it sets (e.g. ``'rate': 'timing.sample_rate_hz'``).

    Raises
    ------
    ConfigError
        A value the schema rejects, naming the launch argument and the key.
    """
    specs = {s.name: s for s in schema_for(read_params_files(config))}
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


#: what view.launch.py starts besides this package: C++ packages of a ROS desktop install
VIEW_PACKAGES = ('robot_state_publisher', 'tf2_ros', 'rviz2')


def require_packages(packages: Sequence[str], argument: str) -> None:
    """Every package of ``packages`` installed (ament index), before a launch returns any
    action: a launch that fails halfway leaves the nodes it started running.

    Raises
    ------
    ConfigError
        Naming the missing packages and the launch argument that asked for them.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    missing = []
    for name in packages:
        try:
            get_package_share_directory(name)
        except PackageNotFoundError:
            missing.append(name)
    if missing:
        raise ConfigError(f"launch argument {argument!r} needs {', '.join(missing)}, not "
                          'installed (a ROS desktop install has them); nothing was started')


def required_node_exit(name: str) -> Any:
    """``on_exit`` of a node the rig cannot run without: the launch shuts down when it
    exits, and fails (``ros2 launch`` exits 1) if it exited with an error.

    Returns a callable ``(event, context)`` as launch's ExecuteProcess takes for on_exit.
    """
    def on_exit(event: Any, context: Any) -> Any:
        from launch.actions import Shutdown
        if context.is_shutdown:
            return None  # stopping anyway (Ctrl-C, another node's exit)
        if event.returncode != 0:
            # an exception in an event handler is what makes launch return 1
            raise RuntimeError(f'{name} exited with code {event.returncode}; the rig cannot '
                               'run without it, so the launch stops everything')
        return [Shutdown(reason=f'{name} exited')]
    return on_exit


def rig_namespaces(namespace: str, rigs: str) -> list[str]:
    """The namespaces of ``rigs`` simulated rigs under ``namespace`` (launch arguments).

    One rig is ``namespace`` itself; N > 1 are ``<namespace>/rig0`` ... ``rig<N-1>``.

    Raises
    ------
    ConfigError
        ``rigs`` is not a whole number of at least 1, naming the launch argument.
    """
    try:
        count = int(rigs)
    except ValueError:
        count = 0
    if count < 1:
        raise ConfigError(f"launch argument 'rigs': {rigs!r} is not a whole number >= 1")
    if count == 1:
        return [namespace]
    base = namespace.strip('/')
    return [f'/{base}/rig{k}' if base else f'/rig{k}' for k in range(count)]
