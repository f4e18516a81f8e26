"""excite: run an identification experiment on a rig through the contract topics, recording it.

    ros2 run rotpend_ros excite --experiment free_decay --record decay.mcap \\
        --ros-args --params-file RIG.yaml [-r __ns:=/rig1]

The rig is simulator_node or driver_node, already running and unchanged; no controller may
publish motor_command meanwhile (refused otherwise). The tool arms driver_node where there is
one, answers every joint_states sample with the experiment's command
(core/identification/experiments.py, with the rig's limits from the same YAML), and records the run
to MCAP in-process: the contract topics plus ``excite/command`` (sensor_msgs/JointState:
header.stamp = the sample the command answers, effort[0] = its volts), which pairs every command
with its sample exactly for ``identify``. It refuses to start unless the rig is at rest, and stops
with zero output on a fault (a driver or simulator reporting ERROR on /diagnostics), an arm-window
breach, the end of the experiment or Ctrl-C. Exit code 0 when the experiment finished, 1 otherwise.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from rotpend_ros.core.topics import JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.identification import experiments as ex
from rotpend_ros.core.messages.bag import BagWriter
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.measure.joint_map import JointMap
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.ros.contract import DIAGNOSTICS_TOPIC, SENSOR_QOS
from rotpend_ros.ros.parameters import override_values
from rotpend_ros.tools.record import RecordNode

#: the topic that pairs each command with the sample it answers
EXCITE_TOPIC = 'excite/command'
EXPERIMENTS = {'free_decay': ex.FreeDecay, 'arm_chirp': ex.ArmChirp, 'arm_prbs': ex.ArmPrbs,
               'friction_sweep': ex.FrictionSweep}
DRIVER_ENABLE = 'driver_node/enable'


class ExciteNode(Node):
    """Steps one experiment per joint_states sample and publishes its command."""

    def __init__(self, experiment_name: str, arm_window: float | None,
                 options: dict[str, float]) -> None:
        super().__init__('rotpend_excite')
        self.cfg = RigConfig(override_values(self))
        rig = self.cfg.rig()
        limits = ex.ExperimentLimits.from_config(self.cfg, arm_window)
        try:
            self.experiment = EXPERIMENTS[experiment_name](rig, limits, **options)
        except TypeError as err:
            raise ConfigError(f'experiment {experiment_name!r}: {err}') from err
        self.joints = JointMap(self.cfg.plant().joint_names)
        self.command_pub = self.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        self.record_pub = self.create_publisher(JointState, EXCITE_TOPIC, 100)
        self.create_subscription(JointState, JOINT_STATES, self.on_state, SENSOR_QOS)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self.on_diagnostics, 10)
        self.last_stamp: tuple[int, int] | None = None
        self.samples = 0
        self.t0: float | None = None
        self.stopped = False

    def on_state(self, msg: JointState) -> None:
        """The experiment's command for this sample (each sample answered once)."""
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if stamp == self.last_stamp or self.stopped:
            return
        self.last_stamp = stamp
        t = stamp[0] + 1e-9 * stamp[1]
        self.t0 = t if self.t0 is None else self.t0
        x = self.joints.state(msg)
        if x is None:
            self.experiment.fault(f'joint_states names {list(msg.name)} are not the rig\'s '
                                  f'{list(self.joints.joint_names)}')
            x = np.full(2 * len(self.joints.joint_names), np.nan)
        n = len(x) // 2
        volts = float(self.experiment.step(t - self.t0, x[:n], x[n:]))
        self.publish(volts, msg.header.stamp)
        self.samples += 1

    def publish(self, volts: float, stamp: Any = None) -> None:
        """The command on motor_command and, paired with its sample, on excite/command."""
        self.command_pub.publish(Float64(data=volts))
        if stamp is not None:
            record = JointState(name=[self.joints.joint_names[0]], effort=[volts])
            record.header.stamp = stamp
            self.record_pub.publish(record)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """A simulator or driver of this rig reporting ERROR stops the experiment."""
        ns = self.get_namespace().rstrip('/')
        for status in msg.status:
            mine = status.name.rsplit('/', 1)[0] == ns
            if mine and status.level == DiagnosticStatus.ERROR and \
                    status.name.endswith(('driver_node', 'simulator_node')):
                values = {kv.key: kv.value for kv in status.values}
                reason = values.get('fault_reason') or status.message
                self.experiment.fault(f'{status.name}: {reason}')

    def zero(self) -> None:
        """Zero output: a few zero commands (best effort), and no more answers."""
        self.stopped = True
        for _ in range(5):
            self.publish(0.0)


def call(node: Node, executor: Any, service: str, value: bool, timeout_s: float
         ) -> tuple[bool, str] | None:
    """SetBool ``service`` (relative name) or None if no such service answers in time."""
    client = node.create_client(SetBool, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        future = client.call_async(SetBool.Request(data=value))
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            return None
        return future.result().success, future.result().message
    finally:
        node.destroy_client(client)


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """Command-line options (ROS arguments already removed)."""
    ap = argparse.ArgumentParser(prog='excite', description=__doc__.splitlines()[0])
    ap.add_argument('--experiment', required=True, choices=sorted(EXPERIMENTS))
    ap.add_argument('--record', type=Path, required=True, help='MCAP file to write')
    ap.add_argument('--overwrite', action='store_true')
    ap.add_argument('--arm-window', type=float,
                    help='rad (default: controller.arm_soft_limit of the YAML)')
    ap.add_argument('--timeout', type=float, default=300.0, help='give up after, s')
    ap.add_argument('--option', action='append', default=[], metavar='NAME=VALUE',
                    help='experiment parameter (amplitude, duration, decay_time, ...)')
    a = ap.parse_args(list(argv))
    if a.record.exists() and not a.overwrite:
        ap.error(f'{a.record} exists (give --overwrite to replace it)')
    try:
        a.options = {k: float(v) for k, v in (o.split('=', 1) for o in a.option)}
    except ValueError:
        ap.error(f'--option takes NAME=VALUE with a number, got {a.option}')
    for key in ('cycles', 'legs', 'bits'):
        if key in a.options:
            a.options[key] = int(a.options[key])
    return a


def run(opts: argparse.Namespace, args: list[str]) -> int:
    """Set up, run the experiment to its end, zero, disarm; the exit code."""
    stop = {'signal': None}

    def on_signal(signum: int, frame: object) -> None:
        stop['signal'] = signum

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    rclpy.init(args=['excite'] + args, signal_handler_options=SignalHandlerOptions.NO)
    opts.record.parent.mkdir(parents=True, exist_ok=True)
    node = recorder = None
    armed = False
    with open(opts.record, 'wb') as stream:
        writer = BagWriter(stream, library='rotpend_ros excite')
        executor = SingleThreadedExecutor()
        try:
            node = ExciteNode(opts.experiment, opts.arm_window, opts.options)
            recorder = RecordNode(writer, [EXCITE_TOPIC])
            executor.add_node(node)
            executor.add_node(recorder)
            problem = start(node, executor)
            if problem:
                print(f'excite: {problem}', file=sys.stderr)
                return 1
            answer = call(node, executor, DRIVER_ENABLE, True, 1.0)  # None: a simulator
            armed = answer is not None and answer[0]
            if answer is not None and not armed:
                print(f'excite: driver_node refused to arm: {answer[1]}', file=sys.stderr)
                return 1
            deadline = time.monotonic() + opts.timeout
            while not node.experiment.done and stop['signal'] is None:
                if time.monotonic() > deadline:
                    node.experiment.fault(f'not finished within {opts.timeout} s')
                    break
                executor.spin_once(timeout_sec=0.1)
                if node.samples == 0 and time.monotonic() > deadline - opts.timeout + 10.0:
                    node.experiment.fault('no joint_states within 10 s: is the rig running?')
            if stop['signal'] is not None:
                node.experiment.fault('interrupted')
            node.zero()
            if armed:
                call(node, executor, DRIVER_ENABLE, False, 1.0)
            for _ in range(5):  # let the recorder take the last samples
                executor.spin_once(timeout_sec=0.02)
        except ConfigError as err:
            print(f'excite: invalid parameters: {err}', file=sys.stderr)
            return 1
        finally:
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, signal.SIG_IGN)
            executor.shutdown()
            for n in (node, recorder):
                if n is not None:
                    n.destroy_node()
            writer.finish(os.environ.get('ROS_DISTRO', 'jazzy'))
            rclpy.try_shutdown()
    e = node.experiment
    print(f'excite: {opts.experiment} {e.status.value}: {e.message or "ok"}; '
          f'{node.samples} samples recorded to {opts.record}')
    return 0 if e.status is ex.Status.DONE else 1


def start(node: ExciteNode, executor: Any, discovery_s: float = 2.0,
          timeout_s: float = 15.0) -> str:
    """Wait for discovery (at least ``discovery_s``, until the rig's joint_states publisher is
    seen, at most ``timeout_s``); '' or why the experiment must not start."""
    start_t = time.monotonic()
    while time.monotonic() - start_t < discovery_s or (
            node.count_publishers(JOINT_STATES) == 0
            and time.monotonic() - start_t < timeout_s):
        executor.spin_once(timeout_sec=0.05)
    others = node.count_publishers(MOTOR_COMMAND) - 1
    if others > 0:
        return (f'{others} other node(s) publish motor_command (controller_node?): stop them '
                'first, an experiment must be the only source of commands')
    if node.count_publishers(JOINT_STATES) == 0:
        return 'no joint_states publisher: start simulator_node or driver_node first'
    # The driver arms only for a live commander: our answers to its samples must flow first.
    while node.samples < 5 and time.monotonic() - start_t < timeout_s:
        executor.spin_once(timeout_sec=0.05)
    if node.samples < 5:
        return f'no joint_states sample within {timeout_s:g} s: is the rig running?'
    return ''


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros excite)."""
    args = list(sys.argv[1:] if argv is None else argv)
    opts = parse(remove_ros_args(['excite'] + args)[1:])
    return run(opts, args)


if __name__ == '__main__':
    raise SystemExit(main())
