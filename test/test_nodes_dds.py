"""The installed executables as separate processes over DDS (what `ros2 run` starts)."""
import itertools
import math

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.testing.processes import NodeProcess, executable, installed_config, ros_env
from rotpend_ros.testing.observer import Recorder

pytestmark = pytest.mark.timeout(180)

EXECUTABLES = ('simulator_node', 'controller_node', 'analyze', 'demo', 'montecarlo')


# Lockstep with a timeout far above any scheduling stall of a loaded machine: every sample
# waits for its command, and the run over DDS is the core simulation's, sample for sample.
DETERMINISTIC = ('simulator.lockstep:=true', 'simulator.lockstep_timeout:=5.0')


def start(installed, domain, name, tmp_path, *params, config=None):
    config = config or installed_config(installed, 'furuta')
    args = ['--ros-args', '--params-file', str(config)]
    for p in params:
        args += ['-p', p]
    return NodeProcess([str(executable(installed, name))] + args,
                       ros_env(installed, domain), tmp_path / f'{name}.log')


def balanced_for(rec, seconds, target=(0.0,)):
    """Last ``seconds`` of samples all within 2 deg of the target (and in balance mode)."""
    d = rec.data
    if len(d.state_t) < 10 or d.mode_at_state[-1] != 'balance':
        return False
    t_end = d.state_t[-1]
    for t, pos in zip(reversed(d.state_t), reversed(d.position)):
        if np.degrees(np.abs(wrap_angle(np.asarray(pos[1:]) - target))).max() > 2.0:
            return False
        if t_end - t >= seconds:
            return True
    return False


def swing_up_over_dds(installed, domain, tmp_path, *params, config=None, target=(0.0,)):
    """Start both nodes, reset, enable, and wait for 3 s of balance; returns the recording."""
    procs = [start(installed, domain, 'simulator_node', tmp_path, *params, config=config),
             start(installed, domain, 'controller_node', tmp_path,
                   'controller.autostart:=false', *params, config=config)]
    try:
        # deep queues on the EventsExecutor: in lockstep the loop outruns real time, and a
        # depth-1 observer kept every other sample (the periods test below needs each one)
        with Recorder(depth=1000, executor='events') as rec:
            rec.wait_for(lambda r: len(r.data.command) > 20 and r.data.modes, 60,
                         'commands flowing and the latched controller/mode')
            assert rec.data.modes[-1][1] == 'idle'
            assert rec.reset_simulator().success
            assert rec.enable_controller(True).success
            rec.wait_for(lambda r: balanced_for(r, 3.0, target), 90,
                         'swing-up and 3 s of balance')
            data = rec.data
            sim_diag = rec.diagnostics_of('simulator_node')
    finally:
        codes = [p.stop() for p in procs]
    assert codes == [0, 0], [p.output() for p in procs]
    return data, sim_diag


@pytest.mark.process
def test_every_executable_is_installed_where_ros2_run_looks(installed):
    for name in EXECUTABLES:
        assert executable(installed, name).is_file()
    assert installed_config(installed, 'furuta').is_file()


@pytest.mark.dds
def test_swing_up_and_balance_in_real_time(installed, ros_domain, tmp_path):
    data, diag = swing_up_over_dds(installed, ros_domain, tmp_path)
    assert data.names == ['arm', 'pendulum']
    stamps = np.diff(data.state_t)
    assert np.all(stamps > 0)  # header.stamp = sample instant, increasing
    modes = [m for k, (_, m) in enumerate(data.modes) if k == 0 or data.modes[k - 1][1] != m]
    # idle until enabled, then swing-up, and balance at the end (a lost catch may go back to
    # swing-up in between); never a fault
    assert modes[:2] == ['idle', 'swing_up'] and modes[-1] == 'balance', modes
    assert 'fault' not in modes
    assert float(diag['round_trip_p50_ms']) > 0 and int(diag['round_trip_count']) > 100
    assert int(diag['commands_rejected']) == 0


@pytest.mark.dds  # lockstep, but its observer must keep up with a faster-than-real-time run
def test_swing_up_and_balance_in_lockstep_with_single_threaded_controller(
        installed, ros_domain, tmp_path):
    data, diag = swing_up_over_dds(installed, ros_domain, tmp_path,
                                   *DETERMINISTIC,
                                   'controller.executor:=single_threaded')
    assert diag['lockstep'] == 'True'
    # Lockstep stamps are simulated time: whole sample periods apart (a best-effort observer
    # may miss a sample, the controller waits for none).
    periods = np.diff(np.asarray(data.state_t[-500:])) * 500.0
    np.testing.assert_allclose(periods, np.round(periods), atol=1e-6)
    assert np.median(periods) == pytest.approx(1.0)


@pytest.mark.dds
def test_nan_command_is_refused_counted_and_the_plant_sees_zero(
        installed, ros_domain, tmp_path):
    sim = start(installed, ros_domain, 'simulator_node', tmp_path)
    try:
        with Recorder() as rec:
            rec.wait_for(lambda r: len(r.data.state_t) > 10, 60, 'joint_states')
            start_count = len(rec.data.state_t)
            bad_values = itertools.cycle((math.nan, math.inf, -math.inf))

            def rejected_after_publishing(r):
                # Publish until discovery has matched us and the counter shows the refusals.
                r.publish_command(next(bad_values))
                return int(r.diagnostics_of('simulator_node').get('commands_rejected', 0)) >= 3

            rec.wait_for(rejected_after_publishing, 30, 'rejections in diagnostics')
            rec.wait_for(lambda r: len(r.data.state_t) > start_count + 200, 30, 'samples')
            diag = rec.diagnostics_of('simulator_node')
            positions = np.asarray(rec.data.position[start_count:])
    finally:
        assert sim.stop() == 0
    assert float(diag['applied_command_v']) == 0.0
    np.testing.assert_allclose(positions[:, 1], math.pi)  # still hanging at rest
    np.testing.assert_allclose(positions[:, 0], 0.0)


@pytest.mark.dds
def test_gains_change_at_run_time_and_bad_gains_are_rejected(installed, ros_domain, tmp_path):
    ctl = start(installed, ros_domain, 'controller_node', tmp_path)
    try:
        with Recorder() as rec:
            rec.wait_for(lambda r: bool(r.data.modes), 60, 'controller/mode')

            def set_param(name, value):
                v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
                req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
                return rec.call(SetParameters, '/controller_node/set_parameters', req).results[0]

            good = set_param('controller.r_weight', 2.0)
            bad = set_param('controller.r_weight', 0.0)
            physics = set_param('plant.m2', 0.5)
    finally:
        assert ctl.stop() == 0
    assert good.successful
    assert not bad.successful and 'r_weight' in bad.reason
    assert not physics.successful  # physics is read-only


@pytest.mark.process
@pytest.mark.parametrize('node', ['simulator_node', 'controller_node'])
@pytest.mark.parametrize('yaml_line, expected', [
    ('    plant: {m22: 0.1}', "unknown parameter 'plant.m22'"),
    ('    plant: {m2: -0.1}', "'plant.m2': -0.1 is out of range [0.0001, 100.0] kg"),
    ('    timing: {sample_rate_hz: 1.0e6}', "'timing.sample_rate_hz'"),
    ('    controller: {fall_deg: 15.0}',
     "'controller.fall_deg' = 15.0 and 'controller.catch_deg' = 20.0"),
])
def test_bad_yaml_stops_the_node_with_exit_1_naming_the_key(
        installed, ros_domain, tmp_path, node, yaml_line, expected):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n' + yaml_line + '\n')
    proc = start(installed, ros_domain, node, tmp_path, config=bad)
    code = proc.popen.wait(120)
    proc.stop()
    assert code == 1
    assert expected in proc.output()


@pytest.mark.dds
def test_default_qos_subscriber_and_absolute_diagnostics_in_a_namespace(installed, ros_domain,
                                                                        tmp_path):
    """joint_states is published reliable keep-last, so a plain default-QoS subscription
    receives it; diagnostics go to /diagnostics whatever the namespace, naming the rig."""
    import threading

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from rotpend_ros.testing.processes import wait_for

    config = installed_config(installed, 'furuta')
    sim = NodeProcess([str(executable(installed, 'simulator_node')), '--ros-args',
                       '--params-file', str(config), '-r', '__ns:=/rig7'],
                      ros_env(installed, ros_domain), tmp_path / 'sim_ns.log')
    context = rclpy.Context()
    rclpy.init(context=context)
    got = {'states': 0, 'diag': []}
    try:
        node = rclpy.create_node('default_qos_listener', context=context)
        node.create_subscription(JointState, '/rig7/joint_states',
                                 lambda m: got.__setitem__('states', got['states'] + 1), 10)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: got['diag'].extend(m.status), 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        stop = threading.Event()

        def spin_until_stopped():
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)
        spin = threading.Thread(target=spin_until_stopped)
        spin.start()
        try:
            assert wait_for(lambda: got['states'] > 50 and got['diag'], 30.0)
        finally:
            stop.set()
            spin.join()
        status = got['diag'][0]
        assert status.name == '/rig7/simulator_node' and status.hardware_id == 'furuta:/rig7'
    finally:
        rclpy.try_shutdown(context=context)
        assert sim.stop() == 0, sim.output()
