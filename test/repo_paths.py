"""Paths of this checkout, anchored at the repository root (never the working directory), and
the executables setup.py installs."""
import ast
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
CORE = REPO / 'rotpend_ros' / 'core'
SHIPPED_CONFIGS = sorted(CONFIG.glob('*.yaml'))
#: a hardware file (config/<rig>_rig.yaml: what the hardware adds) and the rig file under it
HARDWARE_SUFFIX = '_rig'


def layers(path: pathlib.Path) -> list[pathlib.Path]:
    """The params files a shipped config is used as, in order (later keys win, as in ROS): a
    hardware file <rig>_rig.yaml on its rig's <rig>.yaml, any other file alone."""
    if path.stem.endswith(HARDWARE_SUFFIX):
        return [path.with_name(path.stem[:-len(HARDWARE_SUFFIX)] + '.yaml'), path]
    return [path]


def executables() -> dict[str, str]:
    """setup.py's EXECUTABLES literal, name -> entry point (setup.py itself cannot be imported:
    it calls setup())."""
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no EXECUTABLES')
