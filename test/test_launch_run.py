"""The launch files run against a stand-in of launch's API (launch is not on PyPI): it records
the actions they create, so the nodes, their parameters and namespaces are checked for real
argument values.  The repository's top level has share/rotpend_ros's layout (config/, launch/,
urdf/), so the stand-in package share is the checkout itself."""
import runpy
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rotpend_ros.core.schema import ConfigError

pytestmark = pytest.mark.unit

SHARE = str(Path.cwd())


class Recorded:
    """Any launch action: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_api(monkeypatch):
    """Fake launch, launch_ros and the package share lookup."""
    modules = {
        'launch': {'LaunchDescription': Recorded},
        'launch.actions': {'DeclareLaunchArgument': Recorded, 'OpaqueFunction': Recorded,
                           'IncludeLaunchDescription': Recorded, 'Shutdown': Recorded},
        'launch.conditions': {'IfCondition': Recorded},
        'launch.launch_description_sources': {'PythonLaunchDescriptionSource': Recorded},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Recorded},
    }
    for name, attributes in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        monkeypatch.setitem(sys.modules, name, module)
    import ament_index_python.packages as packages
    monkeypatch.setattr(packages, 'get_package_share_directory', lambda name: SHARE)


def run(name, **given):
    """The nodes a launch file starts with launch arguments ``given`` (others: defaults)."""
    description = runpy.run_path(f'launch/{name}')['generate_launch_description']()
    actions = description.args[0]
    context = {a.args[0]: a.kwargs['default_value'] for a in actions
               if a.kwargs.get('description') is not None}
    unknown = set(given) - set(context)
    assert not unknown, unknown
    context.update(given)
    opaque = next(a for a in actions if 'function' in a.kwargs)
    started = opaque.kwargs['function'](context)
    nodes = {a.kwargs['executable']: a.kwargs for a in started if 'executable' in a.kwargs}
    includes = [a for a in started if 'launch_arguments' in a.kwargs]
    assert len(nodes) + len(includes) == len(started)
    return nodes, includes, context


def test_sim_starts_simulator_and_controller_with_overrides(launch_api):
    nodes, includes, _ = run('sim.launch.py', rig='double_serial', namespace='rig1',
                             rate='1000', lockstep='true', view='true')
    assert set(nodes) == {'simulator_node', 'controller_node'}
    for kwargs in nodes.values():
        config, overrides = kwargs['parameters']
        assert config == f'{SHARE}/config/double_serial.yaml' and Path(config).exists()
        assert overrides == {'timing.sample_rate_hz': 1000.0, 'simulator.lockstep': True}
        assert kwargs['namespace'] == 'rig1' and kwargs['package'] == 'rotpend_ros'
    (view,) = includes
    assert view.args[0].args[0] == f'{SHARE}/launch/view.launch.py'
    assert dict(view.kwargs['launch_arguments']) == {
        'config': f'{SHARE}/config/double_serial.yaml', 'namespace': 'rig1',
        'use_sim_time': 'true'}  # lockstep: simulated stamps


def test_sim_defaults_leave_the_file_alone(launch_api):
    nodes, includes, _ = run('sim.launch.py')
    assert nodes['simulator_node']['parameters'] == [f'{SHARE}/config/furuta.yaml', {}]
    assert includes == []  # view:=false


def test_a_bad_params_file_stops_the_launch_before_any_node(launch_api, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(Path('config/furuta.yaml').read_text().replace('m2: 0.1326', 'm2: -1.0'))
    with pytest.raises(ConfigError, match="'plant.m2'"):
        run('sim.launch.py', config=str(bad))
    with pytest.raises(ConfigError, match="'plant.m2'"):
        run('hardware.launch.py', config=str(bad))


def test_sim_bad_argument_stops_with_a_message(launch_api):
    with pytest.raises(ConfigError, match="launch argument 'rate'"):
        run('sim.launch.py', rate='fast')


def test_an_unknown_rig_or_missing_config_is_named(launch_api, tmp_path):
    with pytest.raises(ConfigError, match="launch argument 'rig'.*furuta_rig"):
        run('sim.launch.py', rig='nope')
    with pytest.raises(ConfigError, match="launch argument 'config'"):
        run('view.launch.py', config=str(tmp_path / 'missing.yaml'))


def test_hardware_splits_driver_and_controller_keys(launch_api):
    nodes, (view,), _ = run('hardware.launch.py', transport='can', can_interface='slcan',
                            can_channel='/dev/ttyACM0', autostart='false', view='true')
    assert dict(view.kwargs['launch_arguments'])['config'] == f'{SHARE}/config/furuta.yaml'
    assert set(nodes) == {'driver_node', 'controller_node'}
    assert nodes['driver_node']['parameters'][2] == {
        'driver.transport': 'can', 'driver.can_interface': 'slcan',
        'driver.can_channel': '/dev/ttyACM0'}
    assert nodes['controller_node']['parameters'][2] == {'controller.autostart': False}
    for kwargs in nodes.values():  # the rig's file, then the hardware's: later keys win
        assert kwargs['parameters'][:2] == [f'{SHARE}/config/furuta.yaml',
                                            f'{SHARE}/config/furuta_rig.yaml']
        assert len(kwargs['parameters']) == 3


def test_hardware_defaults_leave_the_files_alone(launch_api):
    nodes, includes, _ = run('hardware.launch.py')
    files = [f'{SHARE}/config/furuta.yaml', f'{SHARE}/config/furuta_rig.yaml']
    assert nodes['driver_node']['parameters'] == [*files, {}]
    assert nodes['controller_node']['parameters'] == [*files, {}]
    assert includes == []  # view:=false


def test_hardware_config_replaces_the_rig_file_and_hardware_the_hardware_file(
        launch_api, tmp_path):
    rig = tmp_path / 'rig.yaml'
    rig.write_text(Path('config/furuta.yaml').read_text().replace('m2: 0.1326', 'm2: 0.14'))
    board = tmp_path / 'board.yaml'
    board.write_text('/**:\n  ros__parameters:\n    driver: {port: /dev/ttyACM3}\n')
    nodes, (view,), _ = run('hardware.launch.py', config=str(rig), hardware=str(board),
                            view='true')
    for kwargs in nodes.values():
        assert kwargs['parameters'] == [str(rig), str(board), {}]
    assert dict(view.kwargs['launch_arguments'])['config'] == str(rig)
    nodes, _, _ = run('hardware.launch.py', config=str(rig))  # hardware: the rig's default
    default_hardware = f'{SHARE}/config/furuta_rig.yaml'
    assert nodes['driver_node']['parameters'][:2] == [str(rig), default_hardware]


def test_hardware_checks_the_layered_files_before_any_node(launch_api, tmp_path):
    """A value valid in each file alone but refused in the layered set stops the launch: the
    hardware file's driver.arm_limit below the rig file's controller.arm_hard_limit."""
    rig = tmp_path / 'rig.yaml'
    rig.write_text(Path('config/furuta.yaml').read_text().replace(
        '    controller:\n', '    controller:\n      arm_hard_limit: 100.0\n'))
    board = tmp_path / 'board.yaml'
    board.write_text('/**:\n  ros__parameters:\n    driver: {port: /dev/ttyACM0, '
                     'arm_limit: 90.0}\n')
    with pytest.raises(ConfigError, match="'controller.arm_hard_limit'.*'driver.arm_limit'"):
        run('hardware.launch.py', config=str(rig), hardware=str(board))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    driver: {transport: pigeon}\n')
    with pytest.raises(ConfigError, match="'driver.transport'"):
        run('hardware.launch.py', hardware=str(bad))


def test_hardware_names_a_missing_hardware_file_and_a_hardware_file_as_rig(
        launch_api, tmp_path):
    with pytest.raises(ConfigError, match="launch argument 'hardware'"):
        run('hardware.launch.py', hardware=str(tmp_path / 'missing.yaml'))
    with pytest.raises(ConfigError, match="launch argument 'hardware'.*'double_serial'"):
        run('hardware.launch.py', rig='double_serial')
    with pytest.raises(ConfigError, match="launch argument 'rig'.*hardware file"):
        run('hardware.launch.py', rig='furuta_rig')


def test_hardware_view_include_passes_arguments_view_declares(launch_api):
    _, (view,), _ = run('hardware.launch.py', view='true')
    declared = {a.args[0] for a in runpy.run_path('launch/view.launch.py')[
        'generate_launch_description']().args[0] if a.kwargs.get('description') is not None}
    assert {k for k, _ in view.kwargs['launch_arguments']} <= declared


def test_view_publishes_the_rig_urdf_and_places_it_in_world(launch_api):
    nodes, _, _ = run('view.launch.py', rig='double_serial', namespace='rig1',
                      frame_prefix='rig1/')
    rsp = nodes['robot_state_publisher']['parameters'][0]
    robot = ET.fromstring(rsp['robot_description'])
    assert robot.get('name') == 'rotpend_double_serial'
    assert rsp['frame_prefix'] == 'rig1/'
    assert nodes['robot_state_publisher']['namespace'] == 'rig1'
    tf = nodes['static_transform_publisher']['arguments']
    assert tf == ['--frame-id', 'world', '--child-frame-id', 'rig1/base_link']
    rviz = nodes['rviz2']
    assert rviz['arguments'] == ['-d', f'{SHARE}/urdf/rotpend.rviz']
    assert rviz['remappings'] == [('/robot_description', '/rig1/robot_description')]
    assert rsp['use_sim_time'] is False and rviz['parameters'] == [{'use_sim_time': False}]
    assert 'rviz2' not in run('view.launch.py', rviz='false')[0]


def test_sim_view_include_passes_arguments_view_declares(launch_api):
    _, (view,), _ = run('sim.launch.py', view='true')
    declared = {a.args[0] for a in runpy.run_path('launch/view.launch.py')[
        'generate_launch_description']().args[0] if a.kwargs.get('description') is not None}
    assert {k for k, _ in view.kwargs['launch_arguments']} <= declared


@pytest.mark.parametrize('name, required', [
    ('sim.launch.py', ('simulator_node', 'controller_node')),
    ('hardware.launch.py', ('driver_node', 'controller_node'))])
def test_the_nodes_a_rig_needs_stop_the_launch_when_they_exit(launch_api, name, required):
    """on_exit of each: a clean exit shuts the launch down, a failed one makes it fail (an
    exception in launch's handler: ros2 launch exits 1), and while shutting down, nothing."""
    nodes, _, _ = run(name)
    for executable in required:
        on_exit = nodes[executable]['on_exit']
        running = types.SimpleNamespace(is_shutdown=False)
        [shutdown] = on_exit(types.SimpleNamespace(returncode=0), running)
        assert executable in shutdown.kwargs['reason']
        with pytest.raises(RuntimeError, match=f'{executable} exited with code 1'):
            on_exit(types.SimpleNamespace(returncode=1), running)
        assert on_exit(types.SimpleNamespace(returncode=-2),
                       types.SimpleNamespace(is_shutdown=True)) is None


@pytest.mark.parametrize('name', ['sim.launch.py', 'hardware.launch.py'])
def test_view_without_its_packages_stops_before_any_node(launch_api, monkeypatch, name):
    """view:=true without robot_state_publisher (a pip-installed Jazzy): the error names the
    argument and the package, and no action was returned, so nothing runs orphaned."""
    import ament_index_python.packages as packages

    def share_of(package):
        if package == 'robot_state_publisher':
            raise packages.PackageNotFoundError(package)
        return SHARE
    monkeypatch.setattr(packages, 'get_package_share_directory', share_of)
    with pytest.raises(ConfigError, match=r"'view' needs robot_state_publisher.*nothing was "
                                          r'started'):
        run(name, view='true')
    assert run(name, view='false')[0], 'without view it starts its nodes'


def started_actions(name, **given):
    """Every action the launch file's OpaqueFunction returns for ``given``."""
    description = runpy.run_path(f'launch/{name}')['generate_launch_description']()
    actions = description.args[0]
    context = {a.args[0]: a.kwargs['default_value'] for a in actions
               if a.kwargs.get('description') is not None}
    context.update(given)
    opaque = next(a for a in actions if 'function' in a.kwargs)
    return opaque.kwargs['function'](context)


def test_sim_rigs_are_a_pair_per_namespace_or_one_rigs_node(launch_api):
    pairs = started_actions('sim.launch.py', rigs='2', namespace='lab', rate='500')
    assert [(a.kwargs['namespace'], a.kwargs['executable']) for a in pairs] == [
        ('/lab/rig0', 'simulator_node'), ('/lab/rig0', 'controller_node'),
        ('/lab/rig1', 'simulator_node'), ('/lab/rig1', 'controller_node')]
    (one,) = started_actions('sim.launch.py', rigs='2', namespace='lab', rate='500',
                             one_process='true')
    assert one.kwargs['executable'] == 'rigs_node'
    assert one.kwargs['arguments'] == ['/lab/rig0', '/lab/rig1']
    assert 'namespace' not in one.kwargs and 'name' not in one.kwargs  # would rename every node
    assert one.kwargs['parameters'] == pairs[0].kwargs['parameters']
    (alone,) = started_actions('sim.launch.py', one_process='true')
    assert alone.kwargs['arguments'] == ['/']
    with pytest.raises(ConfigError, match="launch argument 'view' takes one rig"):
        started_actions('sim.launch.py', rigs='2', view='true')
    with pytest.raises(ConfigError, match="launch argument 'rigs'"):
        started_actions('sim.launch.py', rigs='none')
