"""Paper 001's Furuta model: transfer function, energy, linearisation, integration."""
import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from repo_paths import CONFIG
from rotpend_ros.core.model.actuators import CurrentAmplifier, CurrentAmplifierParams
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.model.integrate import integrate
from rotpend_ros.core.plants.furuta import FurutaParams, FurutaPlant
from rotpend_ros.core.model.rig import Rig

PAPER = FurutaParams()
FRICTIONLESS = FurutaParams(motor_coulomb=0.0, arm_coulomb=0.0, pendulum_coulomb=0.0,
                            pendulum_viscous=0.0, i2y=2.8457e-5)


@pytest.mark.unit
def test_yaml_carries_the_paper_values():
    cfg = RigConfig.from_file(CONFIG / 'furuta.yaml')
    assert cfg.section(FurutaParams, 'plant') == PAPER


@pytest.mark.unit
def test_eq19_transfer_functions_match_the_linearisation():
    """theta/T and alpha/T of eq 19 (damping neglected) from the paper's C1..C4."""
    p = FurutaParams(pendulum_viscous=0.0)
    c1 = p.rotor_inertia + p.m1 * p.l11 ** 2 + p.i1z + p.m2 * p.l1 ** 2 + p.i2y
    c2, c3 = p.m2 * p.l1 * p.l21, p.m2 * p.l21 ** 2 + p.i2x
    c4 = p.m2 * p.g * p.l21
    a, b = FurutaPlant(p).linearise(np.zeros(2))
    sys = control.ss(a, b, np.eye(4), np.zeros((4, 1)))
    # eq 19 after cancelling s^2: theta/T = (C3 s^2 - C4) / (s^2 ((C1C3 - C2^2) s^2 - C1C4))
    den = np.array([c1 * c3 - c2 ** 2, 0.0, -c1 * c4, 0.0, 0.0])
    for row, num in ((0, [c3, 0.0, -c4]), (1, [-c2, 0.0, 0.0])):
        tf = control.ss2tf(sys[row, 0])
        got_num, got_den = np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])
        scale = den[0] / got_den[0]
        np.testing.assert_allclose(got_den * scale, den, rtol=1e-9, atol=1e-12 * abs(den[0]))
        # Pad the expected numerator to the state-space numerator's length.
        want = np.concatenate([np.zeros(len(got_num) - len(num)), num])
        np.testing.assert_allclose(got_num * scale, want, rtol=1e-9,
                                   atol=1e-9 * max(abs(np.asarray(num))))


@pytest.mark.unit
def test_upright_input_column_signs_follow_the_contract():
    """Paper 001's input matrix is [0, 0, +, -]: positive torque tips the pendulum back."""
    _, b = FurutaPlant(PAPER).linearise(np.zeros(2))
    assert b[0, 0] == 0 and b[1, 0] == 0 and b[2, 0] > 0 and b[3, 0] < 0


@pytest.mark.slow
def test_energy_is_conserved_without_friction_and_input():
    plant = FurutaPlant(FRICTIONLESS)
    x = np.array([0.3, math.radians(120.0), 2.0, -1.0])
    e0 = plant.total_energy(x)
    f = lambda s: plant.derivative(s, 0.0)  # noqa: E731
    for _ in range(10):  # 10 s in 1 s chunks of 1e-3 s steps
        x = integrate(f, x, 1.0, substeps=1000)
    drift = abs(plant.total_energy(x) - e0) / abs(e0)
    assert drift < 1e-6, drift


@pytest.mark.unit
def test_linearisation_matches_central_differences():
    p = FurutaParams(motor_coulomb=0.0, arm_coulomb=0.0, pendulum_coulomb=0.0,
                     arm_viscous=0.003)
    plant = FurutaPlant(p)
    for q_eq in (np.zeros(2), np.array([0.0, math.pi]), np.array([1.0, 2 * math.pi])):
        a, b = plant.linearise(q_eq)
        x0 = np.concatenate([q_eq, np.zeros(2)])
        h = 1e-6
        a_fd = np.column_stack([(plant.derivative(x0 + h * e, 0.0)
                                 - plant.derivative(x0 - h * e, 0.0)) / (2 * h)
                                for e in np.eye(4)])
        b_fd = (plant.derivative(x0, h) - plant.derivative(x0, -h)) / (2 * h)
        np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(b[:, 0], b_fd, rtol=1e-6, atol=1e-6)


@pytest.mark.unit
def test_linearise_refuses_a_non_equilibrium():
    with pytest.raises(ValueError, match='not an equilibrium'):
        FurutaPlant(PAPER).linearise(np.array([0.0, 0.5]))


@pytest.mark.slow
def test_rk4_agrees_with_scipy_adaptive_integration():
    rig = Rig(FurutaPlant(PAPER), CurrentAmplifier(CurrentAmplifierParams()), 10.0)
    x0 = np.array([0.0, 2.5, 0.0, 0.0])
    volts = lambda t: 3.0 * math.sin(4.0 * t)  # noqa: E731
    x, dt = x0.copy(), 1e-3
    for k in range(2000):
        # RK4 with the input evaluated at the step midpoint vs scipy with the same ZOH input
        x = rig.step(x, volts((k + 0.5) * dt), dt, substeps=4)
    ref = x0.copy()
    for k in range(2000):
        u = volts((k + 0.5) * dt)
        ref = solve_ivp(lambda t, s: rig.derivative(s, u), (0.0, dt), ref, rtol=1e-11,
                        atol=1e-12).y[:, -1]
    np.testing.assert_allclose(x, ref, atol=1e-7)


@pytest.mark.unit
def test_mass_matrix_is_symmetric_positive_definite_and_matches_eq14():
    plant = FurutaPlant(PAPER)
    rng = np.random.default_rng(3)
    p = PAPER
    for _ in range(50):
        q = rng.uniform(-7, 7, 2)
        m = plant.mass_matrix(q)
        assert np.allclose(m, m.T) and np.all(np.linalg.eigvalsh(m) > 0)
        # eq 14's theta_ddot coefficient, with the rotor inertia added (ERRATA)
        s, c = math.sin(q[1]), math.cos(q[1])
        m00 = (p.rotor_inertia + p.m1 * p.l11 ** 2 + p.i1z + p.m2 * p.l1 ** 2
               + p.m2 * p.l21 ** 2 * s * s + p.i2z * s * s + p.i2y * c * c)
        assert m[0, 0] == pytest.approx(m00, rel=1e-12)
        assert m[0, 1] == pytest.approx(p.m2 * p.l1 * p.l21 * c, rel=1e-12, abs=1e-15)


@pytest.mark.unit
def test_pendulum_energy_zero_upright_and_minus_2mgl_hanging():
    plant = FurutaPlant(PAPER)
    assert plant.pendulum_energy(np.zeros(4)) == pytest.approx(0.0)
    hanging = plant.pendulum_energy(np.array([0.0, math.pi, 0.0, 0.0]))
    assert hanging == pytest.approx(-2 * PAPER.m2 * PAPER.g * PAPER.l21)
