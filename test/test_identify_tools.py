"""Sim-to-real through the tools: the identify CLI on recordings of the core simulation of an
off-model rig writes a YAML that fits it, and refuses bad input; the same path through the
contract topics and processes is test_identify_over_topics.py."""
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from repo_paths import REPO
from rotpend_ros.core.identification import experiments as ex
from rotpend_ros.core.messages.bag import BagWriter
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.study import experiments, MEASURED, off_model_values
from rotpend_ros.tools import identify

FURUTA = REPO / 'config' / 'furuta.yaml'
SEED = 3
#: identified within 5 % of the truth; Coulomb within 20 %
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
