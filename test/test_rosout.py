"""/rosout conventions (nodes/common.py): INFO at start-up, on mode changes and on enable,
disable, reset and clear_fault; WARN (throttled) on refused or clamped commands and late
samples; ERROR on a fault with its reason.  Each node runs as a process of the source tree; the
test reads /rosout (rcl_interfaces/msg/Log) or, for the driver, its stderr."""
import math
import re
import sys
import threading
import time

import pytest
from rcl_interfaces.msg import Log, Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from repo_paths import REPO
from rotpend_ros.ros.contract import SENSOR_QOS
from rotpend_ros.testing.processes import NodeProcess, ros_env, wait_for
from rotpend_ros.testing.observer import Recorder

pytestmark = pytest.mark.timeout(120)
FURUTA = str(REPO / 'config' / 'furuta.yaml')
#: what the nodes' /rosout publishers offer (reliable, transient local, depth 1000): the
#: start-up line is received even though it was published before this subscription matched
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Rosout:
    """The /rosout messages of one node, collected by a Recorder's node."""

    def __init__(self, rec: Recorder, node_name: str) -> None:
        self.lines: list[tuple[int, str]] = []
        self.lock = threading.Lock()
        self.name = node_name
        rec.node.create_subscription(Log, '/rosout', self._on_log, ROSOUT_QOS)

    def _on_log(self, msg: Log) -> None:
        if msg.name == self.name:
            with self.lock:
                self.lines.append((msg.level, msg.msg))

    def find(self, level: int, *parts: str) -> str | None:
        """The first line at ``level`` containing every one of ``parts`` (None if none yet)."""
        with self.lock:
            return next((text for lvl, text in self.lines
                         if lvl == level and all(p in text for p in parts)), None)

    def wait(self, level: int, *parts: str, timeout: float = 20.0) -> str:
        """:meth:`find`, waiting up to ``timeout`` s (fails otherwise)."""
        found = wait_for(lambda: self.find(level, *parts), timeout)
        assert found is not None, (level, parts, self.lines)
        return found


def publish_until(rec, volts, seen, timeout=20.0):
    """Publish motor_command ``volts`` (best effort: the first may precede discovery) until
    ``seen()`` returns the line it caused; returns that line."""
    found = wait_for(lambda: rec.publish_command(volts) or wait_for(seen, 0.5), timeout)
    assert found is not None, f'no log line for motor_command {volts}'
    return found


def node_process(name, domain, tmp_path, *params):
    args = [sys.executable, '-m', f'rotpend_ros.nodes.{name}', '--ros-args', '--params-file',
            FURUTA]
    for p in params:
        args += ['-p', p]
    return NodeProcess(args, ros_env(None, domain), tmp_path / f'{name}.log')


def sample(names, position, stamp_s):
    msg = JointState(name=list(names), position=list(position), velocity=[0.0] * len(position))
    msg.header.stamp.sec = int(stamp_s)
    msg.header.stamp.nanosec = int(round((stamp_s % 1.0) * 1e9))
    return msg


@pytest.mark.process
def test_controller_logs_start_mode_changes_late_and_refused_samples_and_faults(
        ros_domain, tmp_path):
    proc = node_process('controller_node', ros_domain, tmp_path, 'controller.autostart:=false')
    try:
        with Recorder(domain_id=ros_domain) as rec:
            log = Rosout(rec, 'controller_node')
            start = log.wait(Log.INFO, 'started:')
            assert 'furuta rig' in start and '500 Hz' in start and 'events executor' in start
            assert 'mode idle' in start
            assert re.search(r'; up \d+\.\d\d s after the process start', start), start
            pub = rec.node.create_publisher(JointState, 'joint_states', SENSOR_QOS)
            assert wait_for(lambda: pub.get_subscription_count() > 0, 20.0)
            assert rec.enable_controller(True).success
            log.wait(Log.INFO, 'enable requested')
            log.wait(Log.INFO, 'mode idle -> swing_up')

            assert wait_for(lambda: rec.node.count_publishers('/motor_command') > 0, 20.0)

            def send(msg):
                """One sample, answered by one motor_command (re-sent if it was lost: best
                effort, and discovery may still be completing on the other side)."""
                count = len(rec.data.command)
                replied = wait_for(lambda: pub.publish(msg) or wait_for(
                    lambda: len(rec.data.command) > count, 1.0), 10.0)
                assert replied, 'no motor_command for the sample'

            send(sample(('arm', 'pendulum'), (0.0, math.pi), 100.0))
            send(sample(('arm', 'pendulum'), (0.0, math.pi), 100.002))
            send(sample(('arm', 'pendulum'), (0.0, math.pi), 100.050))  # 24 samples missing
            # one late sample of three: over the 5 % threshold, one WARN with the figures
            late = log.wait(Log.WARN, "of the last period's joint_states samples were late")
            assert 'the longest gap of the last second 48.0 ms' in late and 'period 2 ms' in late
            send(sample(('arm', 'link'), (0.0, math.pi), 100.052))
            log.wait(Log.WARN, 'joint_states sample refused', "['arm', 'link']")
            # bytes that are no JointState (a CDR header, then a truncated stamp): refused and
            # counted like the wrong names, answered with 0 V, and the node goes on
            send(b'\x00\x01\x00\x00\x10\x00')
            assert rec.data.command[-1] == 0.0

            def refused():
                with rec.lock:
                    return next((int(status['bad_samples'])
                                 for name, status in rec.data.diagnostics.items()
                                 if 'controller' in name and 'bad_samples' in status), 0)
            assert wait_for(lambda: refused() == 2, 5.0), refused()
            send(sample(('arm', 'pendulum'), (20.0, math.pi), 100.054))
            log.wait(Log.ERROR, 'mode swing_up -> fault', 'beyond hard limit')

            # ros2 param set of one side of a cross-key rule: refused, naming both keys
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=15.0)
            req = SetParameters.Request(parameters=[Parameter(name='controller.fall_deg',
                                                              value=value)])
            result = rec.call(SetParameters, '/controller_node/set_parameters', req).results[0]
            assert not result.successful
            assert "'controller.fall_deg' = 15.0 and 'controller.catch_deg' = 20.0" in \
                result.reason
            log.wait(Log.WARN, 'parameter change refused', "'controller.catch_deg'")
            with log.lock:
                info = [text for lvl, text in log.lines if lvl == Log.INFO
                        and 'late joint_states samples back under' not in text]
            assert len(info) == 3, info  # nothing per sample at INFO
    finally:
        assert proc.stop() == 0, proc.output()[-3000:]


@pytest.mark.process
def test_simulator_logs_start_refused_and_clamped_commands_and_reset(ros_domain, tmp_path):
    proc = node_process('simulator_node', ros_domain, tmp_path)
    try:
        with Recorder(domain_id=ros_domain) as rec:
            log = Rosout(rec, 'simulator_node')
            start = log.wait(Log.INFO, 'started:')
            assert 'furuta rig' in start and 'real time x1' in start
            assert 'events executor' in start
            rec.wait_for(lambda r: len(r.data.state_t) > 5, 20.0, 'joint_states')
            publish_until(rec, math.nan,
                          lambda: log.find(Log.WARN, 'motor_command nan refused: applying 0 V'))
            publish_until(rec, 100.0,
                          lambda: log.find(Log.WARN, 'motor_command 100 V clamped to 10 V'))
            assert rec.reset_simulator().success
            log.wait(Log.INFO, 'reset to the initial state')
    finally:
        assert proc.stop() == 0, proc.output()[-3000:]


@pytest.mark.hil
def test_driver_logs_start_arming_refused_commands_and_faults_with_their_reason(
        ros_domain, tmp_path):
    from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup, wait_driver_ready

    def find(level, *parts):
        return next((t for t in driver.output().splitlines()
                     if t.startswith(f'[{level}]') and all(p in t for p in parts)), None)

    def line(level, *parts):
        found = wait_for(lambda: find(level, *parts), 20.0)
        assert found is not None, (level, parts, driver.output()[-3000:])
        return found

    with Recorder(domain_id=ros_domain) as rec, \
            EmulatedRig(EmulatedRigSetup(via='serial', controller=False, rt_priority=0,
                                         # without real time, one 50 ms feedback gap on a
                                         # loaded host would latch stale_encoder first:
                                         # this test is the watchdog's
                                         params={'driver.stale_timeout': 0.5}), tmp_path,
                        ros_domain) as rig:
        driver = rig.children['driver']
        start = line('INFO', 'started:')
        assert 'furuta rig' in start and f'transport serial {rig.bridge.paths[0]}' in start
        assert 'at 1000000 baud' in start and 'events executor' in start  # driver.executor
        assert wait_driver_ready(rec, 30.0)[0], f'driver up: {rec.driver_diag()}'
        publish_until(rec, math.inf, lambda: find('WARN', 'motor_command inf refused'))
        publish_until(rec, 100.0, lambda: find('WARN', 'motor_command 100 V clamped to 10 V'))
        time.sleep(0.1)  # longer than the watchdog: no live commander
        assert not rec.enable_driver(True).success
        line('WARN', 'enable refused: no motor_command in the last 50 ms', 'controller_node')
        # the test's publisher is the commander: one command, then enable within the watchdog
        assert wait_for(lambda: rec.publish_command(0.0) or rec.enable_driver(True).success,
                        10.0)
        line('INFO', 'enable: armed')
        # nobody sends motor_command: the watchdog faults, with its reason, at ERROR
        line('ERROR', 'fault command_watchdog: no motor_command for')
        assert not rec.enable_driver(True).success
        line('WARN', 'enable refused: fault latched')
        assert rec.clear_fault().success
        line('INFO', 'clear_fault: cleared: command_watchdog')


@pytest.mark.process
def test_a_throttle_lets_one_warning_through_per_period():
    from rotpend_ros.ros.log import Throttle
    gate, other = Throttle(60.0), Throttle(60.0)
    assert gate() and not gate() and not gate()
    assert other()  # one gate per kind of warning
    assert Throttle(0.0)() and Throttle(0.0)()
