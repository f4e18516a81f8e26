"""The live view without ROS: joint transforms from the URDF (core/model/kinematics.py) against
scipy's rotations and the rigs' geometry, the sample and rate counters, the section's checks
and the shipped Foxglove layout."""
import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from repo_paths import REPO
from rotpend_ros.core.config import RigConfig, urdf_for
from rotpend_ros.core.live import LiveParams, RateGate, SampleGaps
from rotpend_ros.core.model.kinematics import JointFrames, KinematicsError, urdf_joints
from rotpend_ros.core.schema import ConfigError

pytestmark = pytest.mark.unit

RIGS = ('furuta', 'double_parallel', 'double_serial')


def frames_of(rig):
    urdf = (REPO / 'urdf' / f'{rig}.urdf').read_text()
    cfg = RigConfig.from_file(REPO / 'config' / f'{rig}.yaml')
    return JointFrames(urdf, cfg.plant().joint_names), urdf


def world(frames, positions):
    """Each link's pose in base_link as (Rotation, translation), composed with scipy."""
    poses = {'base_link': (Rotation.identity(), np.zeros(3))}
    for t in frames.transforms(positions):
        rot, at = poses[t.parent]
        poses[t.child] = (rot * Rotation.from_quat(t.rotation), at + rot.apply(t.translation))
    return poses


@pytest.mark.parametrize('rig', RIGS)
def test_each_transform_is_the_urdf_origin_then_the_joint_rotation(rig):
    """Per joint: translation = origin xyz; rotation = rpy (scipy's extrinsic xyz) times the
    rotation about the axis by the joint's value (mimic joints: multiplier x source)."""
    frames, urdf = frames_of(rig)
    joints = urdf_joints(urdf)
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(-10.0, 10.0, len(frames.joint_names))
        by_name = dict(zip(frames.joint_names, q))
        transforms = frames.transforms(q)
        assert [(t.parent, t.child) for t in transforms] == [(j.parent, j.child)
                                                             for j in joints]
        for joint, t in zip(joints, transforms):
            value = (joint.mimic[1] * by_name[joint.mimic[0]] + joint.mimic[2]
                     if joint.mimic else by_name[joint.name])
            want = Rotation.from_euler('xyz', joint.rpy) * Rotation.from_rotvec(
                np.asarray(joint.axis) * value)
            assert (Rotation.from_quat(t.rotation).inv() * want).magnitude() < 1e-12
            assert math.isclose(np.linalg.norm(t.rotation), 1.0, rel_tol=1e-12)
            assert t.translation == joint.xyz
        assert frames.transforms(by_name) == transforms


def test_furuta_geometry_follows_the_sign_conventions():
    """Arm counter-clockwise from above; pendulum 0 upright, a positive angle tilts its top
    toward the direction of positive arm motion (the contract)."""
    frames, _ = frames_of('furuta')
    cfg = RigConfig.from_file(REPO / 'config' / 'furuta.yaml')
    p = cfg.plant().params
    rot, pivot = world(frames, [math.pi / 2, 0.0])['pendulum_link']
    height = frames.transforms([0.0, 0.0])[0].translation[2]
    assert np.allclose(pivot, [0.0, p.l1, height], atol=1e-12)  # the arm along +y
    assert np.allclose(rot.apply([0, 0, 1]), [0, 0, 1], atol=1e-12)  # upright
    rot, _ = world(frames, [0.0, 0.3])['pendulum_link']  # arm along +x: motion is +y
    assert np.allclose(rot.apply([0, 0, 1]), [0, math.sin(0.3), math.cos(0.3)], atol=1e-12)
    rot, _ = world(frames, [0.0, math.pi])['pendulum_link']
    assert np.allclose(rot.apply([0, 0, 1]), [0, 0, -1], atol=1e-12)  # hanging


def test_serial_outer_rod_is_drawn_at_its_absolute_angle():
    """joint_states' pendulum2 is absolute from the vertical: the mimic frame undoes
    pendulum1, so the outer rod's direction depends on pendulum2 alone."""
    frames, _ = frames_of('double_serial')
    for inner in (-1.0, 0.0, 0.7, 2.5):
        rot, _ = world(frames, [0.0, inner, 0.4])['pendulum2_link']
        assert np.allclose(rot.apply([0, 0, 1]), [0, math.sin(0.4), math.cos(0.4)],
                           atol=1e-12)
    values = frames.values([0.1, 0.7, 0.4])
    assert values == {'arm': 0.1, 'pendulum1': 0.7, 'pendulum1_level': -0.7,
                      'pendulum2': 0.4}


def test_generated_and_checked_in_urdfs_give_the_same_frames():
    cfg = RigConfig.from_file(REPO / 'config' / 'double_parallel.yaml')
    names = cfg.plant().joint_names
    q = [0.3, -1.2, 2.0]
    assert JointFrames(urdf_for(cfg), names).transforms(q) == frames_of(
        'double_parallel')[0].transforms(q)


def test_prismatic_and_fixed_joints():
    urdf = '''<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
        <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="2 0 0"/></joint>
      <joint name="weld" type="fixed"><parent link="b"/><child link="c"/>
        <origin xyz="0 0 1"/></joint></robot>'''
    slide, weld = JointFrames(urdf, ['slide']).transforms([0.5])
    assert np.allclose(slide.translation, [1.0, 0.5, 0.0])  # along the rotated unit axis
    assert weld.translation == (0.0, 0.0, 1.0) and weld.rotation == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize('urdf, words', [
    ('<robot', 'not XML'),
    ('<robot><joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>'
     '</robot>', "joint 'j': type 'floating'"),
    ('<robot><joint name="j" type="revolute"><child link="b"/></joint></robot>',
     "joint 'j': needs <parent"),
    ('<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<origin xyz="0 nan 0"/></joint></robot>', "joint 'j' origin xyz"),
    ('<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<axis xyz="0 0 0"/></joint></robot>', "joint 'j': axis is zero"),
    ('<robot><joint name="k" type="revolute"><parent link="a"/><child link="b"/>'
     '</joint></robot>', "joint 'k': 'k' is not one of the joint names"),
])
def test_a_urdf_it_cannot_use_is_refused_by_name(urdf, words):
    with pytest.raises(KinematicsError, match=words.replace('(', r'\(')):
        JointFrames(urdf, ['j'])


def test_sample_gaps_count_lost_repeated_and_restarts():
    gaps = SampleGaps(0.002)
    stamps = [0, 2_000_000, 4_000_000, 10_000_000, 10_000_000, 12_000_000, 1_000_000,
              3_100_000]
    lost = [gaps.observe(s) for s in stamps]
    assert lost == [0, 0, 0, 2, 0, 0, 0, 0]  # 6 and 8 ms missing; a reset starts again
    assert (gaps.received, gaps.lost, gaps.repeated) == (7, 2, 1)


def test_rate_gate_passes_at_most_its_rate_and_counts_the_rest():
    gate = RateGate(60.0)
    passed = [gate(k * 2_000_000) for k in range(500)]  # 1 s at 500 Hz
    assert sum(passed) == gate.passed == 60 and gate.skipped == 440
    assert gate(0)  # a stamp from before (a reset) passes and starts again
    always = RateGate(0.0)
    assert all(always(k) for k in range(10)) and always.skipped == 0


def test_live_section_defaults_and_checks():
    cfg = RigConfig.from_file(REPO / 'config' / 'furuta.yaml')
    params = cfg.section(LiveParams, 'live')
    assert (params.host, params.port) == ('127.0.0.1', 8765)
    with pytest.raises(ConfigError, match="'live.host'"):
        RigConfig({'live.host': 'localhost'}).section(LiveParams, 'live')
    with pytest.raises(ConfigError, match='live.port'):
        RigConfig({'live.port': 70000})


def test_shipped_layout_is_the_generated_one_and_names_the_live_channels():
    """foxglove/rotpend_layout.json is what `python -m rotpend_ros.tools.foxglove_layout`
    writes, is installed, and every topic it reads is a channel of live_node."""
    from rotpend_ros.nodes import live_node
    from rotpend_ros.tools.foxglove_layout import layout_json
    path = REPO / 'foxglove' / 'rotpend_layout.json'
    assert path.read_text() == layout_json()
    assert "('share/' + PACKAGE + '/foxglove', sorted(glob('foxglove/*.json')))" in (
        REPO / 'setup.py').read_text()
    text = json.dumps(json.loads(path.read_text()))
    channels = {live_node.channel_name(t) for t in (
        live_node.JOINT_STATES, live_node.MOTOR_COMMAND, live_node.CONTROLLER_MODE,
        live_node.DIAGNOSTICS)} | {live_node.ROBOT_DESCRIPTION, live_node.TF}
    for panel in ('"ThreeDee"', '"Plot"', '"StateTransitions"', '"DiagnosticsSummary"'):
        assert panel in text, panel
    for topic in channels:
        assert f'"{topic}' in text, topic


def test_bench_live_table_has_a_line_per_row(capsys):
    """bench_live's table from a report (figures made up here: the bench measures them)."""
    from rotpend_ros.benchmarks.bench_live import ROWS, table
    row = {'source_rate_hz': 500.1, 'achieved_rate_hz': 500.0, 'missing_percent': 0.0,
           'late_percent': 0.0, 'period_jitter_p99_ms': 0.0,
           'inner_round_trip': {'p50_ms': 1.0, 'p99_ms': 7.5},
           'observed_round_trip': {'p50_ms': 0.1, 'p99_ms': 8.0},
           'cpu_percent': {'simulator_node': 13.6, 'controller_node': 7.5, 'live': 6.4}}
    report = {'quick': True, 'window_s': 3.0, 'rate_hz': 500.0, 'load_average': [1, 1, 1],
              'rows': {'sim+live': row, 'sim+live+viewer': {'error': 'no viewer'}}}
    text = table(report)
    assert text == capsys.readouterr().out
    lines = text.splitlines()
    assert len(lines) == 4 and lines[2].split()[0] == 'sim+live' and '13.6/7.5/6.4' in lines[2]
    assert lines[3] == 'sim+live+viewer: not measured: no viewer'
    assert [r[0] for r in ROWS] == ['sim', 'sim+live', 'sim+live+viewer',
                                    'sim+live+viewer+stuck']
