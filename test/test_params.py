"""Defaults in one place: the shipped configs resolve as they did, the params tool and the
docs' parameter table (generated at build time, doc/_ext/rotpend_params.py) show the schema."""
import pytest

from repo_paths import layers, REPO, SHIPPED_CONFIGS
from rotpend_ros.core.config import read_params_files, RigConfig, schema_catalogue, schema_for
from rotpend_ros.tools.params import main, markdown_table, text_listing

pytestmark = pytest.mark.unit

#: list keys whose empty value means "the plant's default": resolved_values fills them in
PLANT_DEFAULTED = {'controller.target', 'controller.q_weights', 'simulator.initial_state'}


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_a_shipped_config_resolves_to_its_files_over_the_schema(path):
    """Every key resolves to what the layered files write (the later file winning) or else to
    its schema default; nothing comes from anywhere else."""
    files = layers(path)
    written = read_params_files(files)
    cfg = RigConfig.from_files(files)
    defaults = {spec.name: spec.default for spec in schema_for(written)}
    assert set(written) <= set(defaults), 'a shipped key the schema does not know'
    resolved = cfg.resolved_values()
    for key, value in resolved.items():
        expected = written.get(key, defaults[key])
        if key in PLANT_DEFAULTED and expected == []:
            assert len(value) in (cfg.n_dof - 1, 2 * cfg.n_dof), key
        else:
            assert value == (list(expected) if isinstance(expected, tuple) else expected), key


def test_the_hardware_file_is_layered_on_its_rig():
    assert [p.name for p in layers(REPO / 'config' / 'furuta_rig.yaml')] == [
        'furuta.yaml', 'furuta_rig.yaml']
    assert [p.name for p in layers(REPO / 'config' / 'furuta.yaml')] == ['furuta.yaml']
    hardware = read_params_files([REPO / 'config' / 'furuta_rig.yaml'])
    assert hardware and all(key.startswith('driver.') for key in hardware), \
        'the hardware file holds the driver section only'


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
