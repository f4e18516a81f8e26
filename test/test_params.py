"""Defaults in one place: the shipped configs resolve as they did, the params tool and the
docs' parameter table (generated at build time, doc/_ext/rotpend_params.py) show the schema."""
import json

import pytest

from repo_paths import layers, REPO, SHIPPED_CONFIGS
from rotpend_ros.core.config import RigConfig, schema_catalogue
from rotpend_ros.tools.params import main, markdown_table, text_listing

pytestmark = pytest.mark.unit

# Captured from every shipped config before the YAMLs were cut to what describes each rig, and
# before furuta_rig.yaml was cut to what the hardware adds (it is now checked on furuta.yaml).
RESOLVED = json.loads((REPO / 'test' / 'data' / 'resolved_configs.json').read_text())


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_resolves_to_the_values_it_always_had(path):
    """A hardware file as it is used, layered on its rig's file: the same values as when it
    repeated that file's sections."""
    assert RigConfig.from_files(layers(path)).resolved_values() == RESOLVED[path.name]


def test_the_hardware_file_is_layered_on_its_rig():
    assert [p.name for p in layers(REPO / 'config' / 'furuta_rig.yaml')] == [
        'furuta.yaml', 'furuta_rig.yaml']
    assert [p.name for p in layers(REPO / 'config' / 'furuta.yaml')] == ['furuta.yaml']


def test_every_shipped_config_is_in_the_record():
    assert sorted(RESOLVED) == sorted(p.name for p in SHIPPED_CONFIGS) and len(RESOLVED) >= 5


def test_docs_parameter_table_is_the_schema():
    """The parameters page includes the table doc/_ext generates, and that table has the
    params tool's rows (key, applies to, default, unit, range, description), in its order."""
    import importlib.util
    path = REPO / 'doc' / '_ext' / 'rotpend_params.py'
    spec = importlib.util.spec_from_file_location('rotpend_params', path)
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    page = (REPO / 'doc' / 'parameters.md').read_text()
    assert '{include} _generated/parameters_table.md' in page

    def cells(line):
        return [c.strip() for c in line.strip('|').split(' | ')]
    tool = [cells(line) for line in markdown_table().splitlines()[2:]]
    docs = [cells(line) for line in ext.parameters_markdown().splitlines()[2:]]
    assert len(docs) == len(tool) == len(schema_catalogue())
    for row, ref in zip(docs, tool):
        key, applies, _type, default, unit, range_, read_only, description = row
        assert [key, applies, default, unit, description] == [ref[0], ref[1], ref[2], ref[3],
                                                              ref[5]]
        assert range_.startswith(ref[4]) and read_only in ('yes', 'no')


def test_catalogue_has_every_key_of_every_plant_type():
    names = {s.name for s, _ in schema_catalogue()}
    for path in SHIPPED_CONFIGS:
        assert set(RigConfig.from_files(layers(path)).values) <= names


def test_params_with_a_config_lists_every_key_with_its_resolved_value(capsys):
    path = REPO / 'config' / 'furuta.yaml'
    assert main(['--config', str(path)]) == 0
    out = capsys.readouterr().out
    cfg = RigConfig.from_file(path)
    assert out.count('\n    default ') == len(cfg.specs)
    assert 'swing_up.accel_limit = 45.0\n' in out  # tuned in the YAML
    assert 'timing.sample_rate_hz = 500.0\n' in out  # from the schema
    assert 'unit kg, range 0.0001 .. 100.0' in out


def test_params_layers_several_configs_in_order(capsys):
    """--config once per file: the rig's, then the hardware file (later keys win)."""
    files = layers(REPO / 'config' / 'furuta_rig.yaml')
    assert main([arg for path in files for arg in ('--config', str(path))]) == 0
    out = capsys.readouterr().out
    assert out == text_listing(RigConfig.from_files(files))
    assert 'driver.port = "/dev/ttyUSB0"\n' in out  # the hardware file's
    assert 'swing_up.accel_limit = 45.0\n' in out  # the rig file's
    assert main(['--config', str(files[1]), '--config', str(files[0])]) == 0  # other order
    assert capsys.readouterr().out == text_listing(RigConfig.from_files(files[::-1]))


def test_params_refuses_a_bad_config_by_name(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    plant: {m2: -1.0}\n')
    assert main(['--config', str(bad)]) == 1
    err = capsys.readouterr().err
    assert "'plant.m2'" in err and 'out of range' in err and 'Traceback' not in err
