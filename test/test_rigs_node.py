"""rigs_node: several rigs in one process (one executor, one DDS participant), each rig's
topics and services exactly those of simulator_node and controller_node in its namespace."""
import time

import pytest

from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.topics import (CONTROLLER_MODE, DIAGNOSTICS, HARDWARE_STATE, JOINT_STATES,
                                     MOTOR_COMMAND)
from rotpend_ros.nodes.rigs_node import namespaces_of
from rotpend_ros.ros.launch_args import rig_namespaces
from rotpend_ros.testing.observer import Recorder
from rotpend_ros.testing.processes import executable, installed_config, NodeProcess, ros_env

NODES = ('simulator_node', 'controller_node')


def graph(rec, namespace):
    """What the rig's two nodes offer, as the graph shows it: per node its publishers,
    subscriptions and services (name relative to the namespace, types)."""
    node, out = rec.node, {}
    for name in NODES:
        def relative(pairs):
            return {(t[len(namespace) + 1:] if t.startswith(namespace + '/') else t, tuple(types))
                    for t, types in pairs}
        try:
            out[name] = (
                relative(node.get_publisher_names_and_types_by_node(name, namespace)),
                relative(node.get_subscriber_names_and_types_by_node(name, namespace)),
                relative(node.get_service_names_and_types_by_node(name, namespace)))
        except Exception:  # noqa: BLE001  (rclpy's NodeNameNonExistentError: not discovered)
            return None
    return out


def balanced(rec, seconds):
    """The rig's pendulum within 2 deg for the last ``seconds`` s, the controller in balance."""
    since = rec.balanced_since(2.0)
    return rec.mode == 'balance' and since is not None and time.monotonic() - since >= seconds


@pytest.mark.dds
@pytest.mark.timeout(60)
def test_two_rigs_in_one_process_balance_on_their_own_namespaced_topics(
        installed, ros_domain, tmp_path):
    config = installed_config(installed, 'furuta')
    params = ['--params-file', str(config), '-p', 'timing.sample_rate_hz:=500.0',
              # near upright at rest: the test is of the rigs' loops, not of the swing-up
              '-p', 'simulator.initial_state:=[0.0, 0.05, 0.0, 0.0]']
    env = ros_env(installed, ros_domain)
    rigs = NodeProcess([str(executable(installed, 'rigs_node')), '/rig0', '/rig1',
                        '--ros-args', *params], env, tmp_path / 'rigs_node.log')
    # the same two executables alone in /solo: what each rig's graph must equal
    solo = [NodeProcess([str(executable(installed, name)), '--ros-args', '-r', '__ns:=/solo',
                         *params], env, tmp_path / f'{name}.log') for name in NODES]
    recorders = []
    try:
        recorders = [Recorder(ns, domain_id=ros_domain) for ns in ('/rig0', '/rig1')]
        rec0 = recorders[0]
        graphs = {}

        def discovered_alike(rec):
            graphs.update({ns: graph(rec, ns) for ns in ('/rig0', '/rig1', '/solo')})
            return (all(g and all(g[n][0] and g[n][2] for n in NODES) for g in graphs.values())
                    and graphs['/rig0'] == graphs['/rig1'] == graphs['/solo'])
        try:
            rec0.wait_for(discovered_alike, 20.0, 'the graph of /rig0, /rig1 and /solo')
        except TimeoutError as err:
            raise AssertionError(f'{err}: {graphs}') from None
        publishers = {t for n in NODES for t, _ in graphs['/rig0'][n][0]}
        assert {JOINT_STATES, MOTOR_COMMAND, CONTROLLER_MODE, HARDWARE_STATE,
                DIAGNOSTICS} <= publishers
        codes = [p.stop() for p in solo]
        assert codes == [0, 0], [p.output() for p in solo]
        for ns, rec in zip(('/rig0', '/rig1'), recorders):
            rec.wait_for(lambda r: balanced(r, 2.0), 20.0, f'{ns} balanced for 2 s')
            assert rec.data.names == ['arm', 'pendulum']
            # the rig's own count of the commands it took (the observer is best effort)
            rec.wait_for(lambda r: float(r.diagnostics_of(f'{ns}/simulator_node').get(
                'commands_received', 0)) >= 500, 10.0,
                f"{ns} took 500 commands ({rec.diagnostics_of(f'{ns}/simulator_node')})")
        diagnostics = rec0.data.diagnostics
        for ns in ('/rig0', '/rig1'):
            for name in NODES:
                assert f'{ns}/{name}' in diagnostics, sorted(diagnostics)
    finally:
        for rec in recorders:
            rec.close()
        for p in solo:
            p.stop()
        code = rigs.stop()
    assert code == 0, rigs.output()
    out = rigs.output()
    assert out.count('started: furuta rig') == 4 and 'events executor' in out


@pytest.mark.unit
def test_rigs_node_takes_one_valid_namespace_per_rig(capsys):
    assert namespaces_of(['rigs_node', 'rig0', '/lab/rig1', '--ros-args', '-p', 'a:=1']) == [
        '/rig0', '/lab/rig1']
    for bad, words in ((['rig-0'], "namespace 'rig-0'"), (['/a', 'a'], "'/a' given twice"),
                       ([], 'NAMESPACE')):
        with pytest.raises(SystemExit) as stop:
            namespaces_of(['rigs_node', *bad])
        assert stop.value.code == 2
        assert words in capsys.readouterr().err


@pytest.mark.unit
def test_launch_rigs_are_namespaced_under_the_namespace():
    assert rig_namespaces('', '1') == [''] and rig_namespaces('lab', '1') == ['lab']
    assert rig_namespaces('', '3') == ['/rig0', '/rig1', '/rig2']
    assert rig_namespaces('/lab/', '2') == ['/lab/rig0', '/lab/rig1']
    for bad in ('0', 'four', '-1'):
        with pytest.raises(ConfigError, match="launch argument 'rigs'"):
            rig_namespaces('', bad)
