"""The hardware page's section "A rig, command by command" (doc/hardware.md) is commands a
user types: each names an installed executable, a schema key with a valid value, a service of
the right type, a lifecycle transition, a topic the nodes publish.  pty_bridge is installed as
an executable and answers --help."""
import re
import subprocess
import sys

import pytest
import yaml

from repo_paths import CONFIG, executables, REPO
from rotpend_ros.core.config import RigConfig, schema_for
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.host.params import DriverParams

PAGE = (REPO / 'doc' / 'hardware.md').read_text()
SECTION = PAGE[PAGE.index('## A rig, command by command'):
               PAGE.index('## Logging conventions (/rosout)')]
RIG = CONFIG / 'furuta.yaml'  # $CFG: the rig
HW = CONFIG / 'furuta_rig.yaml'  # $HW: what its hardware adds, layered on it
FILES = [RIG, HW]
NODES = REPO / 'rotpend_ros' / 'nodes'


def services() -> dict[str, str]:
    """Fully qualified service name (node not namespaced) -> type, from the nodes' sources."""
    out = {}
    for path in NODES.glob('*_node.py'):
        for srv_type, name in re.findall(r"create_service\((\w+), '([^']+)'", path.read_text()):
            out[f'/{path.stem}/{name[2:]}' if name.startswith('~/') else f'/{name}'] = srv_type
    return out


@pytest.mark.unit
def test_pty_bridge_is_a_console_script_of_its_module():
    assert executables()['pty_bridge'] == 'rotpend_ros.tools.pty_bridge:main'
    from rotpend_ros.tools import pty_bridge
    assert callable(pty_bridge.main)


@pytest.mark.unit
def test_every_ros2_run_names_an_installed_executable():
    names = re.findall(r'ros2 run rotpend_ros (\w+)', SECTION)
    assert {'pty_bridge', 'device_emulator', 'driver_node', 'controller_node'} <= set(names)
    assert set(names) <= set(executables())


@pytest.mark.unit
def test_every_key_the_section_sets_is_a_schema_key_with_a_valid_value():
    keys = {s.name for s in schema_for({})}
    pairs = [(k, v.strip('`')) for k, v in re.findall(r'-p\s+([\w.]+):=(\S+)', SECTION)]
    pairs += re.findall(r'`(driver\.\w+): ([^`]+)`', SECTION)
    assert len(pairs) >= 15, pairs
    for key, text in pairs:
        assert key in keys, key
        link = {'driver.transport': 'can'} if key.startswith('driver.can_') else {}
        cfg = RigConfig.from_files(FILES, {**link, key: yaml.safe_load(text)})
        LinkSpec.from_params(cfg.section(DriverParams, 'driver'), cfg.n_dof)  # a known CAN iface
    assert {v for k, v in pairs if k == 'driver.can_interface'} == {'socketcan', 'slcan', 'pcan'}


@pytest.mark.unit
def test_every_command_passes_the_rig_file_then_the_hardware_file():
    """$CFG is the rig's file, $HW the hardware file that adds the driver section; every node
    and the emulator get both, in that order (ROS: later params files win)."""
    assert re.search(r'^CFG=.*/share/rotpend_ros/config/furuta\.yaml\s', SECTION, re.M)
    assert re.search(r'^HW=.*/share/rotpend_ros/config/furuta_rig\.yaml\s', SECTION, re.M)
    text = SECTION.replace('\n', ' ')
    nodes = re.findall(r'ros2 run rotpend_ros (\w+_node) --ros-args (.*?)(?: -p |`|$)', text)
    assert len(nodes) >= 3, nodes
    for name, args in nodes:
        assert args.split()[:4] == ['--params-file', '$CFG', '--params-file', '$HW'], name
    for args in re.findall(r'device_emulator (--config.*?)(?:`|$)', text):
        assert args.split()[:4] == ['--config', '$CFG', '--config', '$HW'], args
    assert '--params-file $CFG' in text
    assert text.count('$CFG') == text.count('$HW'), 'every $CFG layered with $HW'


@pytest.mark.unit
def test_a_single_emulator_config_keeps_working():
    from rotpend_ros.tools.device_emulator import parse_args
    args = parse_args(['--config', str(RIG), '--transport', 'serial', '--port', '/dev/null'])
    assert args.config == [str(RIG)]
    assert RigConfig.from_files(args.config).values == RigConfig.from_file(RIG).values


@pytest.mark.unit
def test_every_service_call_names_a_service_of_that_type():
    known = services()
    calls = re.findall(r'ros2 service call (\S+) std_srvs/srv/(\w+)', SECTION)
    assert {name for name, _ in calls} == {'/driver_node/enable', '/driver_node/clear_fault',
                                           '/driver_node/calibrate', '/enable'}
    for name, srv_type in calls:
        assert known.get(name) == srv_type, (name, srv_type, known)


@pytest.mark.unit
def test_lifecycle_commands_are_driver_transitions():
    from rclpy.lifecycle import LifecycleNode

    from rotpend_ros.nodes.driver_node import DriverNode
    assert issubclass(DriverNode, LifecycleNode)
    used = re.findall(r'ros2 lifecycle set /driver_node (\w+)', SECTION)
    assert used == ['configure', 'activate', 'deactivate', 'cleanup', 'shutdown']


@pytest.mark.unit
def test_param_set_example_is_refused_naming_both_keys():
    key, value = re.search(r'ros2 param set /controller_node ([\w.]+) (\S+?)`', SECTION).groups()
    spec = next(s for s in schema_for({}) if s.name == key)
    assert not spec.read_only
    from rotpend_ros.core.schema import ConfigError
    with pytest.raises(ConfigError, match=f"'{key}' = {float(value)!r} and "
                                          r"'controller\.catch_deg' = 20\.0"):
        RigConfig.from_files(FILES, {key: float(value)})


@pytest.mark.process
def test_emulator_and_bridge_options_exist():
    from rotpend_ros.tools.device_emulator import parse_args
    lines = re.findall(r'device_emulator (--config.*?)(?:`|\n)', SECTION.replace('\n', ' '))
    assert len(lines) == 2, lines
    for line in lines:  # SystemExit on an unknown option
        args = parse_args(line.replace('$CFG', str(RIG)).replace('$HW', str(HW)).split())
        assert args.config == [str(RIG), str(HW)]  # layered in that order
    help_text = subprocess.run(
        [sys.executable, '-m', 'rotpend_ros.tools.pty_bridge', '--help'], capture_output=True,
        text=True, cwd=REPO, check=True).stdout
    for option in re.findall(r'pty_bridge (--[\w-]+)', SECTION):
        assert option in help_text


@pytest.mark.unit
def test_topics_the_section_reads_exist():
    from rotpend_ros.ros import contract as topics  # the contract's names and QoS
    published = set()
    for path in NODES.glob('*.py'):
        for name in re.findall(r"create_publisher\(\s*\w+, ('[^']+'|[A-Z_]+)", path.read_text()):
            # a literal, or a name of the contract (ros/contract, core/topics)
            published.add(name.strip("'") if name.startswith("'") else getattr(topics, name))
    assert {topics.JOINT_STATES, topics.MOTOR_COMMAND, topics.CONTROLLER_MODE} <= published
    published |= {'/diagnostics', '/rosout'}  # DIAGNOSTICS_TOPIC; rclpy's log topic
    topics = re.findall(r'ros2 topic echo (/[\w/]+)', SECTION)
    assert topics
    for topic in topics:
        assert topic in published or topic.lstrip('/') in published, topic


@pytest.mark.dds
def test_installed_pty_bridge_answers_help(installed, ros_domain):
    from rotpend_ros.testing.processes import executable, ros_env
    done = subprocess.run([str(executable(installed, 'pty_bridge')), '--help'],
                          capture_output=True, text=True, timeout=60,
                          env=ros_env(installed, ros_domain))  # what sourcing setup.bash sets
    assert done.returncode == 0, done.stderr
    assert '--link-dir' in done.stdout and 'null-modem' in done.stdout
