"""Sim-to-real through the contract topics: excite records MCAP, identify reads it and writes a
YAML, and controller_node on that YAML balances the off-model rig; through the hardware path
(device_emulator playing the off-model rig, driver_node over a serial pty) and through
simulator_node (lockstep). A module of its own, so that its process-tier test runs beside the
core identification tests of test_identify_tools.py in the parallel phase."""
import math
import subprocess
import sys

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.study import write_params_file
from rotpend_ros.testing.emulated_rig import (EmulatedRig, EmulatedRigSetup, wait_balanced,
                                              wait_driver_ready)
from rotpend_ros.testing.observer import Recorder
from rotpend_ros.testing.processes import NodeProcess, ros_env, wait_for
from rotpend_ros.tools import identify
from test_identify_tools import assert_identified, FURUTA, SEED, truth_and_measured


#: the chirp shorter than the default: the identification needs less than a lab's careful runs
RUNS = (('free_decay', []), ('arm_chirp', ['--option=duration=20']),
        ('friction_sweep', []))


def excite(env, tmp_path, name, options, params_file):
    out = tmp_path / f'{name}.mcap'
    done = subprocess.run([sys.executable, '-m', 'rotpend_ros.tools.excite', '--experiment',
                           name, '--record', str(out), *options, '--ros-args', '--params-file',
                           str(params_file)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return out


@pytest.fixture
def truth_file(tmp_path):
    cfg = RigConfig.from_file(str(FURUTA))
    truth, measured = truth_and_measured(cfg)
    from rotpend_ros.core.config import read_params_file
    path = tmp_path / 'truth.yaml'
    # On the hardware path the host turns volts into mA with its own K_A; the device's
    # amplifier then delivers current_scale times that (its gain off calibration).
    scale = truth['actuator.k_a'] / cfg.values['actuator.k_a']
    write_params_file({**read_params_file(str(FURUTA)), **truth,
                       'emulator.current_scale': scale}, path,
                      f'off-model Furuta, seed {SEED}: the rig the device plays')
    return path, truth, measured


def at_rest(observer):
    """The last half second of joint_states: pendulum hanging and still, arm still."""
    with observer.lock:
        d = observer.data
        q = np.array([p for t, p in zip(d.state_rx, d.position) if t > d.state_rx[-1] - 0.5]) \
            if d.state_rx else np.zeros((0, 2))
    # a few dozen samples judge stillness: an observer starved on a loaded host drops
    # samples (best effort), and 100 of the 250 a half second carries was asked before
    if len(q) < 25:
        return False
    hanging = np.abs((q[:, 1:] - math.pi + math.pi) % (2 * math.pi) - math.pi)
    return hanging.max() < 0.03 and np.ptp(q, axis=0).max() < 0.01


@pytest.mark.hil
@pytest.mark.timeout(600)
def test_identify_through_the_hardware_path_then_balance(tmp_path, ros_domain, truth_file):
    path, truth, measured = truth_file
    # A new DDS participant joining (each excite run) stalls driver_node's I/O for about
    # 0.33 s on this machine in the thread mode: timeouts above that here.
    # At the hardware-path tests' rate (hil_rate.py): at 500 Hz this rig and the excite runs
    # kept both CPUs 80-90 % busy, and the host's stalls tripped the device's 100 ms
    # watchdog in five runs of five one afternoon.
    from hil_rate import HIL_PARAMS, hil_config
    rig_config = hil_config(tmp_path)
    setup = EmulatedRigSetup(via='serial', config=str(rig_config), emulator_config=str(path),
                             controller=False, params={**HIL_PARAMS,
                                                       'driver.stale_timeout': 1.0,
                                                       'driver.watchdog_timeout': 1.0})
    observer = Recorder(domain_id=ros_domain)
    rig = EmulatedRig(setup, tmp_path / 'rig', ros_domain)
    # UDP only, as driver_node itself does: after a process with a shared-memory port exits
    # (each excite run), Fast DDS can block a publish for its 1 s port health check, and once in
    # CI controller_node's motor_command stopped for exactly 1.000 s (command watchdog).
    rig.env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    rig.start()
    try:
        assert wait_driver_ready(observer, 60.0)[0], observer.driver_diag()
        env = ros_env(None, ros_domain, {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})
        recordings = []
        for name, options in RUNS:
            recordings.append(excite(env, tmp_path, name, options, rig_config))
            rig.children['emulator'].send('settle')  # a hand stops the pendulum
            assert wait_for(lambda: at_rest(observer), 20.0), 'the rig did not come to rest'
        out = tmp_path / 'identified.yaml'
        assert identify.main(['--config', str(rig_config), *map(str, recordings), *measured,
                              '--out', str(out)]) == 0
        # The pendulum's friction from the decay envelope (lost samples left out swing by swing).
        assert_identified(out, truth)
        # Arm only once the new controller's commands flow (as arm_rig does; the excite
        # runs' commands are already in the observer): its latched mode can arrive before its
        # participant has matched the driver's, and the driver's 1 s watchdog then trips.
        seen = len(observer.data.command)
        rig.start_controller(str(out))
        assert wait_for(lambda: observer.mode and len(observer.data.command) > seen + 10, 60.0)
        assert observer.enable_driver(True).success
        since = wait_balanced(observer, 3.0, 60.0)
        assert since is not None, f'no balance on the identified YAML: {observer.driver_diag()}'
    finally:
        rig.close()
        observer.close()


@pytest.mark.process
@pytest.mark.timeout(600)
def test_identify_through_simulator_node_then_balance(tmp_path, ros_domain, truth_file):
    path, truth, measured = truth_file
    env = ros_env(None, ros_domain)
    lockstep = ['-p', 'simulator.lockstep:=true', '-p', 'simulator.lockstep_timeout:=5.0']
    sim = NodeProcess([sys.executable, '-m', 'rotpend_ros.nodes.simulator_node', '--ros-args',
                       '--params-file', str(path), *lockstep], env, tmp_path / 'simulator.log')
    observer = Recorder(domain_id=ros_domain)
    controller = None
    try:
        recordings = []
        for name, options in RUNS:
            recordings.append(excite(env, tmp_path, name, options, FURUTA))
            assert observer.reset_simulator().success
        out = tmp_path / 'identified.yaml'
        assert identify.main(['--config', str(FURUTA), *map(str, recordings), *measured,
                              '--out', str(out)]) == 0
        assert_identified(out, truth)
        controller = NodeProcess([
            sys.executable, '-m', 'rotpend_ros.nodes.controller_node', '--ros-args',
            '--params-file', str(out)], env, tmp_path / 'controller.log')
        since = wait_balanced(observer, 3.0, 90.0)
        assert since is not None, 'no balance of the off-model plant on the identified YAML'
    finally:
        for child in (controller, sim):
            if child is not None:
                child.stop()
        observer.close()
