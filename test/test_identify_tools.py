"""Sim-to-real through the tools (issue 8): excite records MCAP through the contract topics,
identify reads it and writes a YAML, and controller_node on that YAML balances the off-model
rig. Through the hardware path (device_emulator playing the off-model rig, driver_node over a
serial pty) and through simulator_node (lockstep); plus the identify CLI on recordings of the
core simulation and its refusals of bad input."""
import math
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from repo_paths import REPO
from rotpend_ros.core.identification import experiments as ex
from rotpend_ros.core.messages.bag import BagWriter
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.study import (experiments, MEASURED, off_model_values,
                                                   write_params_file)
from rotpend_ros.tools import identify
from rotpend_ros.testing.emulated_rig import HilRig, HilSetup, wait_balanced, wait_driver_ready
from rotpend_ros.testing.processes import NodeProcess, ros_env, wait_for
from rotpend_ros.testing.observer import Recorder

FURUTA = REPO / 'config' / 'furuta.yaml'
SEED = 3
#: identified within 5 % of the truth (issue 8); Coulomb within 20 %
RIGID = ('plant.i2x', 'plant.i2z', 'plant.i1z', 'actuator.k_a')


def truth_and_measured(cfg):
    truth = off_model_values(cfg, SEED)
    return truth, [f'--measured={k}={truth[k]}' for k in MEASURED]


def write_recording(path, traj, names=None):
    """An MCAP as excite writes it: joint_states and excite/command per sample."""
    names = list(names or traj.joint_names)
    with open(path, 'wb') as stream:
        writer = BagWriter(stream)
        writer.channel('/joint_states', 'sensor_msgs/msg/JointState', {})
        writer.channel('/excite/command', 'sensor_msgs/msg/JointState', {})
        for t, q, u in zip(traj.t, traj.q, traj.u):
            stamp_ns = int(round((100.0 + t) * 1e9))
            msg = JointState(name=names, position=[float(v) for v in q],
                             velocity=[0.0] * len(names), effort=[0.0] * len(names))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
            writer.write('/joint_states', serialize_message(msg), stamp_ns)
            cmd = JointState(name=names[:1], effort=[float(u)])
            cmd.header.stamp = msg.header.stamp
            writer.write('/excite/command', serialize_message(cmd), stamp_ns + 1000)
        writer.finish()


def assert_identified(path, truth):
    got = RigConfig.from_file(str(path)).values
    for key in RIGID:
        assert got[key] == pytest.approx(truth[key], rel=0.05), key
    coulomb = truth['plant.arm_coulomb'] + truth['plant.motor_coulomb']
    total = got['plant.arm_coulomb'] + got['plant.motor_coulomb']
    assert total == pytest.approx(coulomb, rel=0.2)
    for key in ('plant.pendulum_viscous', 'plant.pendulum_coulomb'):
        print(key, got[key], 'truth', truth[key], f'{100 * (got[key] / truth[key] - 1):+.1f} %')
    nominal = RigConfig.from_file(str(FURUTA)).values['plant.pendulum_coulomb']
    assert got['plant.pendulum_coulomb'] != nominal, 'pendulum Coulomb not identified (held)'
    assert got['plant.pendulum_coulomb'] == pytest.approx(truth['plant.pendulum_coulomb'],
                                                          rel=0.2)


# --- the identify command on recordings of the core simulation ------------------------------

@pytest.fixture(scope='module')
def core_recordings(tmp_path_factory):
    cfg = RigConfig.from_file(str(FURUTA))
    truth, measured = truth_and_measured(cfg)
    true_cfg = cfg.with_values(**{k.replace('.', '__'): v for k, v in truth.items()})
    out = tmp_path_factory.mktemp('recordings')
    runs = dict(experiments(cfg))
    runs['arm_prbs'] = ex.ArmPrbs(cfg.rig(), ex.ExperimentLimits.from_config(cfg), duration=4.0)
    paths = []
    for name, experiment in runs.items():
        traj = ex.run_experiment(true_cfg.plant_simulator(), experiment, 120.0, name)
        paths.append(out / f'{name}.mcap')
        write_recording(paths[-1], traj)
    return cfg, truth, measured, paths


@pytest.mark.slow
def test_identify_writes_a_yaml_that_fits_the_rig(core_recordings, tmp_path, capsys):
    """Fit on three runs, validate on a held-out one, plot: within the issue's bounds."""
    cfg, truth, measured, paths = core_recordings
    out, png = tmp_path / 'rig.yaml', tmp_path / 'fit.png'
    code = identify.main(['--config', str(FURUTA), *map(str, paths[:3]), '--validate',
                          str(paths[3]), *measured, '--out', str(out), '--plot', str(png)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert 'validation on arm_prbs.mcap' in text and 'fitted' in text
    vaf = [float(v) for v in re.findall(r'vaf_percent ([\d.]+)', text)]
    assert len(vaf) == 2 and min(vaf) > 95.0, text
    assert png.stat().st_size > 10_000
    assert '95 %' in out.read_text()
    assert_identified(out, truth)


def refused(args, tmp_path, capsys):
    out = tmp_path / 'never.yaml'
    code = identify.main(['--config', str(FURUTA), *map(str, args), '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    return err


@pytest.mark.slow
def test_identify_refuses_bad_recordings_with_a_message(core_recordings, tmp_path, capsys):
    cfg, truth, measured, paths = core_recordings
    assert 'missing.mcap' in refused([tmp_path / 'missing.mcap'], tmp_path, capsys)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 20)
    assert 'junk.mcap' in refused([junk], tmp_path, capsys)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(paths[0].read_bytes()[:5000])
    assert 'cut.mcap' in refused([cut], tmp_path, capsys)


@pytest.mark.slow
def test_identify_refuses_runs_without_commands_other_plants_and_no_excitation(
        tmp_path, capsys):
    cfg = RigConfig.from_file(str(FURUTA))
    traj = ex.run_experiment(cfg.plant_simulator(), ex.ArmPrbs(
        cfg.rig(), ex.ExperimentLimits.from_config(cfg), duration=2.0), 30.0, 'prbs')
    plain = tmp_path / 'plain.mcap'
    with open(plain, 'wb') as stream:  # joint_states only, as `record` alone writes it
        writer = BagWriter(stream)
        writer.channel('/joint_states', 'sensor_msgs/msg/JointState', {})
        msg = JointState(name=['arm', 'pendulum'], position=[0.0, math.pi])
        writer.write('/joint_states', serialize_message(msg), 1)
        writer.finish()
    assert 'excite/command' in refused([plain], tmp_path, capsys)
    other = tmp_path / 'other.mcap'
    write_recording(other, traj.__class__(traj.t, np.column_stack([traj.q, traj.q[:, 1]]),
                                          traj.u, ('arm', 'pendulum1', 'pendulum2')))
    assert 'another plant type' in refused([other], tmp_path, capsys)
    still = tmp_path / 'still.mcap'
    write_recording(still, traj.__class__(traj.t, np.tile([0.0, math.pi], (len(traj.t), 1)),
                                          np.zeros(len(traj.t)), ('arm', 'pendulum')))
    assert refused([still], tmp_path, capsys)  # nothing moved: not exciting enough


# --- through the contract topics, with processes ------------------------------------------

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
    # 0.33 s on this machine (issue 11 section 0, not yet fixed): timeouts above that here.
    # At the hardware-path tests' rate (hil_rate.py): at 500 Hz this rig and the excite runs
    # kept both CPUs 80-90 % busy, and the host's stalls tripped the device's 100 ms
    # watchdog in five runs of five one afternoon.
    from hil_rate import HIL_PARAMS, hil_config
    rig_config = hil_config(tmp_path)
    setup = HilSetup(via='serial', config=str(rig_config), emulator_config=str(path),
                     controller=False, params={**HIL_PARAMS, 'driver.stale_timeout': 1.0,
                                               'driver.watchdog_timeout': 1.0})
    observer = Recorder(domain_id=ros_domain)
    rig = HilRig(setup, tmp_path / 'rig', ros_domain)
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
        # Arm only once the new controller's commands flow (as hil.arm_demo does; the excite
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


@pytest.mark.slow
def test_a_recording_with_a_long_gap_is_split_not_interpolated(tmp_path):
    from rotpend_ros.core.identification.recording import (MAX_FILLED_GAP,
                                                           trajectories_from_recording)
    cfg = RigConfig.from_file(str(FURUTA))
    traj = ex.run_experiment(cfg.plant_simulator(), ex.ArmPrbs(
        cfg.rig(), ex.ExperimentLimits.from_config(cfg), duration=6.0), 30.0, 'prbs')
    keep = np.ones(len(traj.t), bool)
    keep[1500:1500 + MAX_FILLED_GAP + 40] = False  # a stalled host lost 100 ms of samples
    keep[3000:3000 + MAX_FILLED_GAP] = False  # a short loss: filled
    path = tmp_path / 'gap.mcap'
    write_recording(path, traj)
    assert len(trajectories_from_recording(path, ('arm', 'pendulum'))) == 1
    cut = SimpleNamespace(t=traj.t[keep], q=traj.q[keep], u=traj.u[keep],
                          joint_names=traj.joint_names)
    write_recording(path, cut)
    parts = trajectories_from_recording(path, ('arm', 'pendulum'))
    assert [p.source for p in parts] == ['gap.mcap[0]', 'gap.mcap[1]']
    assert len(parts[0].t) == 1500
    assert parts[1].t[0] - parts[0].t[0] == pytest.approx(traj.t[1550] - traj.t[0])
    assert len(parts[1].t) == len(traj.t) - 1550, 'the short loss is filled on the grid'
