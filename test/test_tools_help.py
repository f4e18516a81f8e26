"""Every console script that is not a node (tools, benchmarks, campaigns) answers --help with
its usage, exit 0."""
import importlib

import pytest

from repo_paths import executables

pytestmark = pytest.mark.unit

TOOLS = {name: target for name, target in executables().items() if '.nodes.' not in target}


@pytest.mark.parametrize('name', sorted(TOOLS))
def test_help_prints_usage(name, capsys):
    module, func = TOOLS[name].split(':')
    main = getattr(importlib.import_module(module), func)
    with pytest.raises(SystemExit) as stop:
        main(['--help'])
    assert stop.value.code == 0
    assert 'usage:' in capsys.readouterr().out
