"""Paths of this checkout, anchored at the repository root (never the working directory), and
the executables setup.py installs."""
import ast
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
CORE = REPO / 'rotpend_ros' / 'core'
SHIPPED_CONFIGS = sorted(CONFIG.glob('*.yaml'))


def executables() -> dict[str, str]:
    """setup.py's EXECUTABLES literal, name -> entry point (setup.py itself cannot be imported:
    it calls setup())."""
    tree = ast.parse((REPO / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no EXECUTABLES')
