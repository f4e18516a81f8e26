"""launch/*.launch.py checked statically (launch is not on PyPI): every executable, config,
included launch file and launch argument they name exists, every parameter they set is a schema
key; and the shared argument conversion (tools/launch_args.py)."""
import ast
import re
from pathlib import Path

import pytest

from repo_paths import layers
from rotpend_ros.core.config import read_params_files, schema_for
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.ros.launch_args import hardware_config, parameter_overrides, rig_config

pytestmark = pytest.mark.unit

LAUNCH = Path('launch')
FILES = ('sim.launch.py', 'hardware.launch.py', 'view.launch.py')
PACKAGE = 'rotpend_ros'
#: executables of other packages the launch files start, with the parameters they set there
EXTERNAL = {('robot_state_publisher', 'robot_state_publisher'): {
    'robot_description', 'frame_prefix', 'publish_frequency', 'ignore_timestamp',
    'use_sim_time'},
            ('tf2_ros', 'static_transform_publisher'): set(),
            ('rviz2', 'rviz2'): {'use_sim_time'}}


def module_constants(tree: ast.Module) -> dict:
    """Module-level NAME = literal assignments."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(
                node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return out


def calls(tree: ast.AST, name: str) -> list[ast.Call]:
    """Every call of a function or class called ``name``."""
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        getattr(n.func, 'id', None) == name or getattr(n.func, 'attr', None) == name)]


def keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def resolve(node: ast.AST, constants: dict):
    """A string constant, or a module constant by name (PACKAGE)."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name) and node.id in constants:
        return constants[node.id]
    return node


def setup_executables() -> set[str]:
    tree = ast.parse(Path('setup.py').read_text())
    return set(module_constants(tree)['EXECUTABLES'])


def schema_keys(configs: Path | list[Path]) -> set[str]:
    """The schema of a params file, or of files layered in order."""
    return {s.name for s in schema_for(read_params_files(configs))}


def default_files(constants: dict) -> list[Path]:
    """The params files a launch file uses with its default arguments, in order: the rig's,
    then (hardware.launch.py) the hardware file layered on it."""
    rig = constants['ARGUMENTS']['rig'][0]
    files = [Path('config', f'{rig}.yaml')]
    if 'hardware' in constants['ARGUMENTS']:
        files.append(Path('config', f'{rig}_rig.yaml'))
    return files


def parsed(name: str):
    tree = ast.parse((LAUNCH / name).read_text())
    return tree, module_constants(tree)


@pytest.mark.parametrize('name', FILES)
def test_launch_is_imported_only_inside_generate_launch_description(name):
    tree, _ = parsed(name)
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert top == [], 'module-level imports: the file must import without launch installed'
    functions = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert functions == ['generate_launch_description']


@pytest.mark.parametrize('name', FILES)
def test_every_launch_configuration_is_declared(name):
    tree, constants = parsed(name)
    declared = set(constants['ARGUMENTS'])
    used = {c.args[0].value for c in calls(tree, 'LaunchConfiguration')
            if c.args and isinstance(c.args[0], ast.Constant)}
    assert used <= declared, used - declared
    # the rest are read by name in a loop over ARGUMENTS: LaunchConfiguration(name)
    loops = [c for c in calls(tree, 'LaunchConfiguration') if isinstance(c.args[0], ast.Name)]
    for call in loops:
        assert call.args[0].id == 'name'
    assert any(isinstance(n, ast.comprehension) and getattr(n.iter, 'id', '') == 'ARGUMENTS'
               for n in ast.walk(tree)), 'arguments declared from ARGUMENTS'
    for argument in declared:
        default, description = constants['ARGUMENTS'][argument]
        assert isinstance(default, str) and description


@pytest.mark.parametrize('name', FILES)
def test_every_executable_exists(name):
    tree, constants = parsed(name)
    ours = setup_executables()
    nodes = calls(tree, 'Node')
    assert nodes
    for call in nodes:
        package = resolve(keyword(call, 'package'), constants)
        executable = resolve(keyword(call, 'executable'), constants)
        if package == PACKAGE:
            names = ([executable] if isinstance(executable, str)
                     else list(constants['EXECUTABLES']))  # Node(executable=name) over them
            assert set(names) <= ours, set(names) - ours
        else:
            assert (package, executable) in EXTERNAL, (package, executable)
            depends = Path('package.xml').read_text()
            assert f'<exec_depend>{package}</exec_depend>' in depends


@pytest.mark.parametrize('name', FILES)
def test_every_file_named_exists(name):
    tree, constants = parsed(name)
    for path in default_files(constants):
        assert path.exists(), path
    for text in (n.value for n in ast.walk(tree)
                 if isinstance(n, ast.Constant) and isinstance(n.value, str)):
        for folder, file in re.findall(r'/(launch|rviz|config|urdf)/([\w.]+\.\w+)', text):
            assert Path(folder, file).exists(), f'{folder}/{file}'
    if 'RVIZ_CONFIG' in constants:
        assert Path('urdf', constants['RVIZ_CONFIG']).exists()
    for call in calls(tree, 'PythonLaunchDescriptionSource'):
        parts = [v.value for v in ast.walk(call) if isinstance(v, ast.Constant)]
        included = [p for p in parts if p.endswith('.launch.py')]
        assert included and all(Path(p.lstrip('/')).exists() for p in included)


@pytest.mark.parametrize('name', FILES)
def test_included_launch_arguments_exist_there(name):
    tree, _ = parsed(name)
    for call in calls(tree, 'IncludeLaunchDescription'):
        source = [v.value for v in ast.walk(call.args[0]) if isinstance(v, ast.Constant)]
        included = Path(next(p for p in source if p.endswith('.launch.py')).lstrip('/'))
        target = module_constants(ast.parse(included.read_text()))['ARGUMENTS']
        passed = keyword(call, 'launch_arguments').func.value  # {...}.items()
        assert {k.value for k in passed.keys} <= set(target)


@pytest.mark.parametrize('name', FILES)
def test_every_parameter_set_is_a_schema_key(name):
    tree, constants = parsed(name)
    keys = schema_keys(default_files(constants))
    tables = {k: v for k, v in constants.items() if k.endswith('PARAMETERS')}
    for table in tables.values():
        assert set(table) <= set(constants['ARGUMENTS'])
        assert set(table.values()) <= keys, set(table.values()) - keys
    for call in calls(tree, 'parameter_overrides'):
        assert getattr(call.args[2], 'id', None) in tables  # the tables checked above
    for call in calls(tree, 'Node'):
        package = resolve(keyword(call, 'package'), constants)
        executable = resolve(keyword(call, 'executable'), constants)
        params = keyword(call, 'parameters')
        literal_keys = {k.value for d in ast.walk(params or ast.List(elts=[]))
                        if isinstance(d, ast.Dict) for k in d.keys}
        allowed = keys if package == PACKAGE else EXTERNAL[(package, executable)]
        assert literal_keys <= allowed, literal_keys - allowed


def test_every_shipped_config_has_the_keys_the_launch_files_set():
    """A rig:= of any shipped config accepts every override (schema depends on plant type)."""
    tables = {}
    for name in FILES:
        tables.update({f'{name}:{k}': v for k, v in parsed(name)[1].items()
                       if k.endswith('PARAMETERS')})
    for config in sorted(Path('config').glob('*.yaml')):
        keys = schema_keys(layers(config))  # a hardware file on its rig's
        for table in tables.values():
            assert set(table.values()) <= keys, (config, set(table.values()) - keys)


def test_setup_installs_launch_rviz_and_urdf():
    text = Path('setup.py').read_text()
    for folder, pattern in (('launch', "glob('launch/*.launch.py')"),
                            ('urdf', "glob('urdf/*.urdf') + glob('urdf/*.rviz')")):
        assert f"'/{folder}', sorted({pattern})" in text
    for pattern in ('launch/*.launch.py', 'urdf/*.urdf', 'urdf/*.rviz'):
        assert list(Path().glob(pattern))


def test_launch_arguments_get_the_schema_types():
    mapping = {'rate': 'timing.sample_rate_hz', 'lockstep': 'simulator.lockstep',
               'channel': 'driver.can_channel', 'port': 'driver.port',
               'baud': 'driver.baud'}
    out = parameter_overrides('config/furuta.yaml', {
        'rate': '1000', 'lockstep': 'true', 'channel': '0', 'port': '', 'baud': '115200'},
        mapping)
    assert out == {'timing.sample_rate_hz': 1000.0, 'simulator.lockstep': True,
                   'driver.can_channel': '0', 'driver.baud': 115200}
    assert isinstance(out['timing.sample_rate_hz'], float)


@pytest.mark.parametrize('value, words', [('fast', "'rate'"), ('1e9', 'out of range'),
                                          ('-5', 'timing.sample_rate_hz')])
def test_a_bad_launch_argument_names_argument_and_key(value, words):
    with pytest.raises(ConfigError) as err:
        parameter_overrides('config/furuta.yaml', {'rate': value},
                            {'rate': 'timing.sample_rate_hz'})
    assert words in str(err.value) and "launch argument 'rate'" in str(err.value)


def test_hardware_launch_layers_the_hardware_file_on_the_rig():
    _, constants = parsed('hardware.launch.py')
    assert [str(p) for p in default_files(constants)] == ['config/furuta.yaml',
                                                          'config/furuta_rig.yaml']
    assert constants['ARGUMENTS']['hardware'][0] == ''  # default: config/<rig>_rig.yaml
    assert hardware_config('.', 'furuta') == 'config/furuta_rig.yaml'
    assert hardware_config('.', 'double_serial', 'config/furuta_rig.yaml') == (
        'config/furuta_rig.yaml')  # any file, for any rig


def test_a_missing_hardware_file_names_the_launch_argument(tmp_path):
    with pytest.raises(ConfigError, match="launch argument 'hardware': no params file .*nope"):
        hardware_config('.', 'furuta', str(tmp_path / 'nope.yaml'))
    with pytest.raises(ConfigError, match="launch argument 'hardware': not given, and rig "
                                          "'double_serial' has no hardware file "
                                          r'config/double_serial_rig\.yaml .*furuta_rig'):
        hardware_config('.', 'double_serial')


def test_a_hardware_file_is_refused_as_the_rig():
    with pytest.raises(ConfigError, match="launch argument 'rig': .*furuta_rig.yaml is a "
                                          'hardware file.*rig:=furuta'):
        rig_config('.', 'furuta_rig')
    assert rig_config('.', 'furuta') == 'config/furuta.yaml'
    assert rig_config('.', 'x', 'config/furuta_rig.yaml') == 'config/furuta_rig.yaml'


def test_launch_arguments_get_the_schema_of_the_layered_files(tmp_path):
    """The layered set's plant type decides the schema: a key only the later file's type has
    is accepted."""
    serial = tmp_path / 'serial.yaml'
    serial.write_text('/**:\n  ros__parameters:\n    plant: {type: double_serial}\n')
    mapping = {'mb': 'plant.mb'}  # double_serial's, not furuta's
    assert parameter_overrides(['config/furuta.yaml', serial], {'mb': '0.5'}, mapping) == {
        'plant.mb': 0.5}
    with pytest.raises(KeyError):
        parameter_overrides([serial, 'config/furuta.yaml'], {'mb': '0.5'}, mapping)
    keys = {s.name for s in schema_for({'plant.type': 'double_serial'})}
    assert schema_keys(['config/furuta.yaml', serial]) == keys
