"""Every console script that is not a node (tools, benchmarks, campaigns) answers --help with
its usage, exit 0."""
import ast
import importlib
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

SETUP = Path(__file__).resolve().parent.parent / 'setup.py'


def executables() -> dict[str, str]:
    """setup.py's EXECUTABLES, read without running setup()."""
    tree = ast.parse(SETUP.read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no EXECUTABLES')


TOOLS = {name: target for name, target in executables().items() if '.nodes.' not in target}


@pytest.mark.parametrize('name', sorted(TOOLS))
def test_help_prints_usage(name, capsys):
    module, func = TOOLS[name].split(':')
    main = getattr(importlib.import_module(module), func)
    with pytest.raises(SystemExit) as stop:
        main(['--help'])
    assert stop.value.code == 0
    assert 'usage:' in capsys.readouterr().out
