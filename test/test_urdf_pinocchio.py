"""The generated URDFs against the project's models, through Pinocchio (an independent
rigid-body dynamics library): mass matrix, velocity forces, gravity, inverse and forward
dynamics at 1000 random states and rates per rig, to 1e-9 relative (norm-wise per state).

Pinocchio's continuous joints take (cos q, sin q); a URDF mimic joint (the serial rig's
``pendulum1_level``) is read as a joint of its own and tied to the one it mimics by the constant
map urdf_q = T q, read from the URDF: then M = T' M_pin T, c = T' c_pin, g = T' g_pin exactly
(Lagrange's equations of the constrained tree, T constant).  Pinocchio's own mimic joints
(``buildModelFromXML(urdf, True)``) are a second route, checked below: its crba handles them
in ``Convention.WORLD`` only (the default LOCAL convention skips the mimic patch, pinocchio PR
#2441, and is wrong with the mimic joint: 28 % off at pendulum1 = 1 rad).
"""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rotpend_ros.core.config import RigConfig, urdf_for

pytestmark = pytest.mark.unit

RIGS = ('furuta', 'double_parallel', 'double_serial')
STATES = 1000
RTOL = 1e-9


def joint_map(urdf: str, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """URDF joint name -> row of T (URDF angle = row @ q), from its mimic tags."""
    rows = {}
    for joint in ET.fromstring(urdf).iter('joint'):
        if joint.get('type') == 'fixed':
            continue
        name, mimic = joint.get('name'), joint.find('mimic')
        if mimic is None:
            rows[name] = np.eye(len(names))[names.index(name)]
        else:
            assert float(mimic.get('offset', '0')) == 0.0
            rows[name] = float(mimic.get('multiplier', '1')) * rows[mimic.get('joint')]
    return rows


class PinocchioRig:
    """A URDF in Pinocchio, in the project's coordinates."""

    def __init__(self, urdf: str, names: tuple[str, ...], g: float) -> None:
        self.model = pin.buildModelFromXML(urdf)
        self.model.gravity.linear = np.array([0.0, 0.0, -g])
        self.data = self.model.createData()
        rows = joint_map(urdf, names)
        self.t = np.zeros((self.model.nv, len(names)))
        self.joints = []
        for jid in range(1, self.model.njoints):
            joint = self.model.joints[jid]
            assert (joint.nq, joint.nv) == (2, 1), 'continuous joints expected'
            self.t[joint.idx_v] = rows[self.model.names[jid]]
            self.joints.append((joint.idx_q, joint.idx_v))

    def configuration(self, q: np.ndarray) -> np.ndarray:
        angles = self.t @ q
        out = np.zeros(self.model.nq)
        for idx_q, idx_v in self.joints:
            out[idx_q:idx_q + 2] = np.cos(angles[idx_v]), np.sin(angles[idx_v])
        return out

    def terms(self, q, qd, qdd):
        """M, c, g, inverse dynamics (tau for qdd) and Coriolis matrix times qd, projected."""
        m, d, t = self.model, self.data, self.t
        pq, pv, pa = self.configuration(q), t @ qd, t @ qdd
        mass = pin.crba(m, d, pq).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        gravity = pin.computeGeneralizedGravity(m, d, pq).copy()
        tau = pin.rnea(m, d, pq, pv, pa).copy()
        coriolis_matrix = pin.computeCoriolisMatrix(m, d, pq, pv).copy()
        bias = pin.nonLinearEffects(m, d, pq, pv).copy() - gravity
        return (t.T @ mass @ t, t.T @ bias, t.T @ gravity, t.T @ tau,
                t.T @ coriolis_matrix @ pv)


def relative_error(actual: np.ndarray, expected: np.ndarray) -> float:
    return float(np.linalg.norm(actual - expected) / np.linalg.norm(expected))


@pytest.fixture(scope='module', params=RIGS)
def rig(request):
    cfg = RigConfig.from_file(Path('config') / f'{request.param}.yaml')
    plant = cfg.plant()
    return request.param, plant, PinocchioRig(urdf_for(cfg), plant.joint_names, plant.params.g)


def test_pinocchio_matches_the_model_at_random_states(rig):
    name, plant, pinocchio_rig = rig
    rng = np.random.default_rng(12)
    n = plant.n_dof
    worst = dict.fromkeys(('M', 'c', 'g', 'rnea', 'C qd', 'aba'), 0.0)
    for _ in range(STATES):
        q = rng.uniform(-2.0 * np.pi, 2.0 * np.pi, n)
        qd = rng.uniform(-15.0, 15.0, n)
        qdd = rng.uniform(-100.0, 100.0, n)
        mass, bias, gravity, tau, cqd = pinocchio_rig.terms(q, qd, qdd)
        want_m = plant.mass_matrix(q)
        want_c = plant.velocity_forces(q, qd)
        want_g = plant.gravity_forces(q)
        errors = {'M': relative_error(mass, want_m), 'c': relative_error(bias, want_c),
                  'g': relative_error(gravity, want_g),
                  'rnea': relative_error(tau, want_m @ qdd + want_c + want_g),
                  'C qd': relative_error(cqd, want_c)}
        # Forward dynamics of the tree (arm torque only, no friction) against the plant's.
        torque = rng.uniform(-1.0, 1.0)
        qdd_pin = np.linalg.solve(mass, plant.input_map() * torque - bias - gravity)
        errors['aba'] = relative_error(qdd_pin, plant.accelerations(q, qd, torque, False))
        for key, value in errors.items():
            worst[key] = max(worst[key], value)
    print(name, {k: f'{v:.2e}' for k, v in worst.items()})
    assert max(worst.values()) < RTOL, (name, worst)


def test_pinocchio_aba_on_the_plain_tree_matches_the_plant():
    """Pinocchio's own forward dynamics (ABA) where the tree has no mimic joint."""
    rng = np.random.default_rng(3)
    for rig_name in ('furuta', 'double_parallel'):
        cfg = RigConfig.from_file(Path('config') / f'{rig_name}.yaml')
        plant = cfg.plant()
        pr = PinocchioRig(urdf_for(cfg), plant.joint_names, plant.params.g)
        assert np.array_equal(pr.t, np.eye(plant.n_dof))
        for _ in range(200):
            q, qd = rng.uniform(-7, 7, plant.n_dof), rng.uniform(-15, 15, plant.n_dof)
            tau = plant.input_map() * rng.uniform(-1, 1)
            qdd = pin.aba(pr.model, pr.data, pr.configuration(q), qd, tau)
            want = plant.accelerations(q, qd, float(tau[0]), False)
            assert relative_error(qdd, want) < RTOL


def test_a_wrong_sign_or_inertia_is_caught():
    """The comparison can fail: a URDF with the pendulum axis flipped differs from the model."""
    cfg = RigConfig.from_file('config/furuta.yaml')
    plant = cfg.plant()
    flipped = urdf_for(cfg).replace('xyz="-1.0 0.0 0.0"', 'xyz="1.0 0.0 0.0"')
    pr = PinocchioRig(flipped, plant.joint_names, plant.params.g)
    q, qd = np.array([0.3, 0.4]), np.array([1.0, -2.0])
    mass = pr.terms(q, qd, np.zeros(2))[0]
    assert relative_error(mass, plant.mass_matrix(q)) > 0.1
    heavier = urdf_for(cfg.with_values(plant__i2z=2 * cfg.values['plant.i2z']))
    pr = PinocchioRig(heavier, plant.joint_names, plant.params.g)
    assert relative_error(pr.terms(q, qd, np.zeros(2))[0], plant.mass_matrix(q)) > 1e-4


def test_paper_inertia_terms_keep_physical_rods_and_say_so():
    """paper_inertia_terms: the URDF has the physical rods (the paper's model is no rigid body)
    and matches the physical model; a note says what differs."""
    cfg = RigConfig.from_file('config/double_parallel.yaml')
    paper = cfg.with_values(plant__paper_inertia_terms=True)
    text = urdf_for(paper)
    assert 'paper_inertia_terms is true' in text
    physical = cfg.plant()
    pr = PinocchioRig(text, physical.joint_names, physical.params.g)
    q = np.array([0.1, 0.7, 2.0])
    mass = pr.terms(q, np.zeros(3), np.zeros(3))[0]
    assert relative_error(mass, physical.mass_matrix(q)) < RTOL
    assert relative_error(mass, paper.plant().mass_matrix(q)) > 1e-3


@pytest.mark.parametrize('rig_name, overrides', [
    ('furuta', {'plant__i2y': 2.8457e-5, 'plant__l11': 0.02, 'plant__rotor_inertia': 1e-3}),
    ('double_parallel', {'plant__j1': 0.0, 'plant__disc_radius': 0.3}),
    ('double_serial', {'plant__mb': 0.0, 'plant__l1': 0.2, 'plant__j2': 1e-3}),
])
def test_pinocchio_matches_with_other_parameters(rig_name, overrides):
    """Parameters the shipped configs leave at zero or at symmetric values (e.g. I2y)."""
    cfg = RigConfig.from_file(Path('config') / f'{rig_name}.yaml').with_values(**overrides)
    plant = cfg.plant()
    pr = PinocchioRig(urdf_for(cfg), plant.joint_names, plant.params.g)
    rng = np.random.default_rng(8)
    for _ in range(200):
        q, qd = rng.uniform(-7, 7, plant.n_dof), rng.uniform(-15, 15, plant.n_dof)
        mass, bias, gravity, _, _ = pr.terms(q, qd, np.zeros(plant.n_dof))
        assert relative_error(mass, plant.mass_matrix(q)) < RTOL
        assert relative_error(bias, plant.velocity_forces(q, qd)) < RTOL
        assert relative_error(gravity, plant.gravity_forces(q)) < RTOL


def test_pinocchio_mimic_model_gives_the_absolute_serial_model():
    """Pinocchio's own mimic joint (no coordinate of its own): crba in the WORLD convention,
    rnea and gravity directly in the absolute angles of joint_states."""
    cfg = RigConfig.from_file('config/double_serial.yaml')
    plant = cfg.plant()
    model = pin.buildModelFromXML(urdf_for(cfg), True)
    assert (model.nq, model.nv) == (6, 3)
    model.gravity.linear = np.array([0.0, 0.0, -plant.params.g])
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(STATES):
        q, qd, qdd = rng.uniform(-7, 7, 3), rng.uniform(-15, 15, 3), rng.uniform(-100, 100, 3)
        pq = np.concatenate([[np.cos(a), np.sin(a)] for a in q])
        mass = pin.crba(model, data, pq, pin.Convention.WORLD).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T
        assert relative_error(mass, plant.mass_matrix(q)) < RTOL
        want = (plant.mass_matrix(q) @ qdd + plant.velocity_forces(q, qd)
                + plant.gravity_forces(q))
        assert relative_error(pin.rnea(model, data, pq, qd, qdd), want) < RTOL
        gravity = pin.computeGeneralizedGravity(model, data, pq)
        assert relative_error(gravity, plant.gravity_forces(q)) < RTOL
