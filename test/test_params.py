"""Defaults in one place: the shipped configs resolve as they did, the params tool and the
README table show the schema."""
import json

import pytest

from repo_paths import REPO, SHIPPED_CONFIGS
from rotpend_ros.core.config import RigConfig, schema_catalogue
from rotpend_ros.tools.params import main, markdown_table

pytestmark = pytest.mark.unit

# Captured from every shipped config before the YAMLs were cut to what describes each rig.
RESOLVED = json.loads((REPO / 'test' / 'data' / 'resolved_configs.json').read_text())


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_resolves_to_the_values_it_always_had(path):
    assert RigConfig.from_file(path).resolved_values() == RESOLVED[path.name]


def test_every_shipped_config_is_in_the_record():
    assert sorted(RESOLVED) == sorted(p.name for p in SHIPPED_CONFIGS) and len(RESOLVED) >= 5


def test_readme_table_is_the_generated_one():
    readme = (REPO / 'README.md').read_text()
    start = readme.index('<!-- params table')
    start = readme.index('\n', start) + 1
    end = readme.index('<!-- end of params table -->')
    assert readme[start:end] == markdown_table()


def test_catalogue_has_every_key_of_every_plant_type():
    names = {s.name for s, _ in schema_catalogue()}
    for path in SHIPPED_CONFIGS:
        assert set(RigConfig.from_file(path).values) <= names


def test_params_with_a_config_lists_every_key_with_its_resolved_value(capsys):
    path = REPO / 'config' / 'furuta.yaml'
    assert main(['--config', str(path)]) == 0
    out = capsys.readouterr().out
    cfg = RigConfig.from_file(path)
    assert out.count('\n    default ') == len(cfg.specs)
    assert 'swing_up.accel_limit = 45.0\n' in out  # tuned in the YAML
    assert 'timing.sample_rate_hz = 500.0\n' in out  # from the schema
    assert 'unit kg, range 0.0001 .. 100.0' in out


def test_params_refuses_a_bad_config_by_name(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    plant: {m2: -1.0}\n')
    assert main(['--config', str(bad)]) == 1
    err = capsys.readouterr().err
    assert "'plant.m2'" in err and 'out of range' in err and 'Traceback' not in err
