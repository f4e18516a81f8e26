"""The URDF generator and its command-line tool: checked-in files current, joint names and
types, the contract's sign convention seen through forward kinematics (Pinocchio), errors."""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from rotpend_ros.core.config import RigConfig, urdf_description, urdf_for
from rotpend_ros.tools import urdf as tool

RIGS = tool.RIGS


@pytest.mark.unit
@pytest.mark.parametrize('rig', RIGS)
def test_checked_in_urdf_is_current(rig):
    text, _ = tool.generate(Path('config') / f'{rig}.yaml')
    assert Path('urdf', f'{rig}.urdf').read_text() == text, (
        f'urdf/{rig}.urdf is stale: run `python -m rotpend_ros.tools.urdf --all-rigs`')


@pytest.mark.unit
@pytest.mark.parametrize('rig', RIGS)
def test_joints_are_joint_states_names_and_continuous(rig):
    cfg = RigConfig.from_file(Path('config') / f'{rig}.yaml')
    root = ET.fromstring(urdf_for(cfg))
    joints = [j for j in root.iter('joint') if j.find('mimic') is None]
    assert tuple(j.get('name') for j in joints) == cfg.plant().joint_names
    assert {j.get('type') for j in root.iter('joint')} == {'continuous'}
    links = {link.get('name') for link in root.iter('link')}
    children = {j.find('child').get('link') for j in root.iter('joint')}
    assert links - children == {'base_link'}  # one tree, rooted at base_link
    for link in root.iter('link'):
        if link.get('name') != 'base_link':
            assert link.find('visual/geometry') is not None
            assert link.find('collision/geometry') is not None


def centre_of_mass(rig: str, q: np.ndarray, link: str) -> np.ndarray:
    """World position of a link's centre of mass at the project's joint angles ``q``."""
    cfg = RigConfig.from_file(Path('config') / f'{rig}.yaml')
    model = pin.buildModelFromXML(urdf_for(cfg))
    data = model.createData()
    names = list(cfg.plant().joint_names)
    angles = {name: q[names.index(name)] for name in names}
    if 'pendulum1_level' in model.names:
        angles['pendulum1_level'] = -angles['pendulum1']
    config = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        a = angles[model.names[jid]]
        config[model.joints[jid].idx_q:model.joints[jid].idx_q + 2] = np.cos(a), np.sin(a)
    pin.forwardKinematics(model, data, config)
    body = ET.fromstring(urdf_for(cfg)).find(f"link[@name='{link}']/inertial/origin")
    com = np.array([float(v) for v in body.get('xyz').split()])
    jid = next(j for j in range(1, model.njoints)
               if model.frames[model.getFrameId(link)].parentJoint == j)
    return data.oMi[jid].act(com)


@pytest.mark.unit
@pytest.mark.parametrize('rig, pendulum', [('furuta', 'pendulum'),
                                           ('double_parallel', 'pendulum1'),
                                           ('double_parallel', 'pendulum2'),
                                           ('double_serial', 'pendulum1')])
def test_positive_pendulum_angle_tilts_toward_positive_arm_motion(rig, pendulum):
    names = list(RigConfig.from_file(Path('config') / f'{rig}.yaml').plant().joint_names)
    n = len(names)
    k = names.index(pendulum)
    upright, tilted, turned = np.zeros(n), np.zeros(n), np.zeros(n)
    tilted[k] = 0.2
    turned[0] = 0.01
    link = f'{pendulum}_link'
    base = centre_of_mass(rig, upright, link)
    pivot_motion = centre_of_mass(rig, turned, link) - base  # positive arm motion
    tilt_motion = centre_of_mass(rig, tilted, link) - base
    assert base[2] > centre_of_mass(rig, np.where(np.arange(n) == k, np.pi, 0.0), link)[2]
    assert float(pivot_motion @ tilt_motion) > 0.0
    assert tilt_motion[2] < 0.0  # tilting from upright lowers it


@pytest.mark.unit
def test_serial_outer_angle_is_absolute():
    """pendulum2 = 0 keeps the outer rod vertical whatever the inner rod does (paper 002)."""
    joint = centre_of_mass('double_serial', np.array([0.0, 0.7, 0.0]), 'encoder_link')
    outer = centre_of_mass('double_serial', np.array([0.0, 0.7, 0.0]), 'pendulum2_link')
    assert np.allclose(outer[:2], joint[:2], atol=1e-12) and outer[2] > joint[2]


@pytest.mark.unit
def test_tool_writes_file_and_stdout(tmp_path, capsys):
    out = tmp_path / 'rig.urdf'
    assert tool.main(['--config', 'config/furuta.yaml', '--out', str(out)]) == 0
    assert out.read_text() == Path('urdf/furuta.urdf').read_text()
    assert tool.main(['--config', 'config/double_serial.yaml']) == 0
    assert capsys.readouterr().out == Path('urdf/double_serial.urdf').read_text()
    assert tool.main(['--all-rigs', '--out-dir', str(tmp_path / 'all')]) == 0
    assert sorted(p.name for p in (tmp_path / 'all').iterdir()) == sorted(
        f'{r}.urdf' for r in RIGS)


@pytest.mark.unit
def test_tool_reports_bad_config_without_traceback(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'plant': {
        'type': 'furuta', 'm2': -1.0}}}}))
    assert tool.main(['--config', str(bad)]) == 1
    err = capsys.readouterr().err
    assert "'plant.m2'" in err and 'Traceback' not in err
    assert tool.main(['--config', str(tmp_path / 'missing.yaml')]) == 1
    assert 'missing.yaml' in capsys.readouterr().err
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**:\n  ros__parameters: [unclosed\n')
    assert tool.main(['--config', str(broken)]) == 1
    assert 'Traceback' not in capsys.readouterr().err


@pytest.mark.unit
def test_paper_inertia_terms_note_goes_to_stderr(tmp_path, capsys):
    cfg = yaml.safe_load(Path('config/double_parallel.yaml').read_text())
    cfg['/**']['ros__parameters']['plant']['paper_inertia_terms'] = True
    path = tmp_path / 'paper.yaml'
    path.write_text(yaml.safe_dump(cfg))
    assert tool.main(['--config', str(path), '--out', str(tmp_path / 'p.urdf')]) == 0
    assert 'note: plant.paper_inertia_terms is true' in capsys.readouterr().err
    assert urdf_description(RigConfig.from_file(path)).notes


@pytest.mark.unit
def test_rviz_config_shows_the_robot_description():
    rviz = yaml.safe_load(Path('urdf/rotpend.rviz').read_text())
    manager = rviz['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'world'
    model = next(d for d in manager['Displays']
                 if d['Class'] == 'rviz_default_plugins/RobotModel')
    assert model['Description Source'] == 'Topic'
    assert model['Description Topic']['Value'] == '/robot_description'
    # robot_state_publisher latches robot_description: RViz must ask for transient local.
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'


@pytest.mark.dds
def test_colcon_installs_urdf_rviz_launch_and_the_urdf_executable(installed, tmp_path):
    import subprocess

    from rotpend_ros.testing.processes import executable, ros_env
    share = installed / 'rotpend_ros' / 'share' / 'rotpend_ros'
    for rig in RIGS:
        assert (share / 'urdf' / f'{rig}.urdf').read_text() == Path(
            'urdf', f'{rig}.urdf').read_text()
    assert (share / 'urdf' / 'rotpend.rviz').exists()
    assert sorted(p.name for p in (share / 'launch').iterdir()) == [
        'hardware.launch.py', 'sim.launch.py', 'view.launch.py']
    out = tmp_path / 'f.urdf'
    run = subprocess.run([str(executable(installed, 'urdf')), '--config',
                          str(share / 'config' / 'furuta.yaml'), '--out', str(out)],
                         env=ros_env(installed, 0), capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert ET.fromstring(out.read_text()).get('name') == 'rotpend_furuta'
