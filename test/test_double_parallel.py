"""Parallel double pendulum (paper 000): the model against the paper, energy and control."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from plant_checks import assert_linearisation_matches, assert_mass_matrix_spd, energy_drift
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.lqr import is_controllable
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.plants.double_parallel import DoubleParallelParams, DoubleParallelPlant
from rotpend_ros.core.studies.closed_loop import run_configured

CONFIG = Path(__file__).resolve().parent.parent / 'config'
PAPER = CONFIG / 'double_parallel.yaml'
STRONG = CONFIG / 'double_parallel_strong.yaml'
# Table 1 of paper 000, typed here independently of the config file.
J0, J1, J2, C0, C1, C2 = 0.06, 0.008, 0.002, 0.004, 0.0031, 0.00088
M1, M2, L1, L2, L, G = 0.25, 0.13, 0.24, 0.13, 0.172, 9.8
KM, KB, R = 0.005, 0.001, 2.0
# beta_project = -beta_paper: the state map between the two conventions.
FLIP = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def paper_linear_model(hanging: bool) -> tuple[np.ndarray, np.ndarray]:
    """Paper 000 eq 26 (upright, E, F, G) or eq 30 (hanging, E1, F1, G1) as printed."""
    s = 1.0 if hanging else -1.0  # the coupling's sign: -m l L upright, +m l L hanging
    e = np.eye(6)
    e[3:, 3:] = [[J0 + M1 * L ** 2 + M2 * L ** 2, s * M1 * L1 * L, s * M2 * L2 * L],
                 [s * M1 * L1 * L, J1 + M1 * L1 ** 2, 0.0],
                 [s * M2 * L2 * L, 0.0, J2 + M2 * L2 ** 2]]
    f = np.zeros((6, 6))
    f[:3, 3:] = np.eye(3)
    f[3, 3] = -(C0 + KM * KB / R)
    f[4, 1], f[4, 4] = -s * M1 * G * L1, -C1
    f[5, 2], f[5, 5] = -s * M2 * G * L2, -C2
    g = np.array([[0.0], [0.0], [0.0], [KM / R], [0.0], [0.0]])
    return np.linalg.solve(e, f), np.linalg.solve(e, g)


def paper_equations(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Paper 000 eqs 18-19 as printed (paper sign, no friction): P and p."""
    a_d, b1, b2 = qd[0], q[1], q[2]
    b1_d, b2_d = qd[1], qd[2]
    p11 = J0 + M1 * L1 ** 2 * math.sin(b1) ** 2 + M1 * L ** 2 + M2 * L2 ** 2 * math.sin(b2) ** 2 \
        + M2 * L ** 2
    p12, p13 = -M1 * L1 * L * math.cos(b1), -M2 * L2 * L * math.cos(b2)
    big_p = np.array([[p11, p12, p13], [p12, J1 + M1 * L1 ** 2, 0.0],
                      [p13, 0.0, J2 + M2 * L2 ** 2]])
    p1 = (M1 * L1 ** 2 * b1_d * a_d * math.sin(2 * b1) + M1 * L1 * L * b1_d ** 2 * math.sin(b1)
          + M2 * L2 ** 2 * b2_d * a_d * math.sin(2 * b2) + M2 * L2 * L * b2_d ** 2 * math.sin(b2))
    p2 = -M1 * L1 ** 2 * a_d ** 2 * math.sin(b1) * math.cos(b1) - M1 * G * L1 * math.sin(b1)
    p3 = -M2 * L2 ** 2 * a_d ** 2 * math.sin(b2) * math.cos(b2) - M2 * G * L2 * math.sin(b2)
    return big_p, np.array([p1, p2, p3])


@pytest.fixture(scope='module')
def paper_rig():
    return RigConfig.from_file(PAPER).rig()


@pytest.mark.unit
@pytest.mark.parametrize('hanging', [False, True])
def test_paper_linear_models_reproduced(paper_rig, hanging):
    q_eq = np.array([0.0, math.pi, math.pi]) if hanging else np.zeros(3)
    a, b = paper_rig.linearise(q_eq)
    a_paper, b_paper = paper_linear_model(hanging)
    np.testing.assert_allclose(a, FLIP @ a_paper @ FLIP, rtol=1e-9, atol=1e-9 * np.abs(a).max())
    np.testing.assert_allclose(b, FLIP @ b_paper, rtol=1e-9, atol=1e-9 * np.abs(b).max())


@pytest.mark.unit
def test_paper_flag_reproduces_paper_nonlinear_equations():
    paper = DoubleParallelPlant(DoubleParallelParams(paper_inertia_terms=True))
    full = DoubleParallelPlant(DoubleParallelParams())
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, qd = rng.uniform(-4, 4, 3), rng.uniform(-5, 5, 3)
        big_p, p = paper_equations(FLIP[:3, :3] @ q, FLIP[:3, :3] @ qd)
        flip = FLIP[:3, :3]
        np.testing.assert_allclose(paper.mass_matrix(q), flip @ big_p @ flip, rtol=1e-12)
        np.testing.assert_allclose(paper.velocity_forces(q, qd) + paper.gravity_forces(q),
                                   flip @ p, rtol=1e-10, atol=1e-12)
        # The restored rotational term (ERRATA) adds J_j sin^2 b_j to the disc inertia.
        extra = full.mass_matrix(q)[0, 0] - paper.mass_matrix(q)[0, 0]
        assert extra == pytest.approx(J1 * math.sin(q[1]) ** 2 + J2 * math.sin(q[2]) ** 2)


@pytest.mark.unit
def test_objective_equilibrium_controllable(paper_rig):
    a, b = paper_rig.linearise(np.array([0.0, 0.0, math.pi]))
    assert is_controllable(a, b)
    assert np.max(np.linalg.eigvals(a).real) > 1.0  # pendulum 1 up is unstable


@pytest.mark.unit
@pytest.mark.parametrize('q_eq', [[0.0, 0.0, math.pi], [0.3, math.pi, math.pi], [0, 0, 0]])
def test_linearisation_matches_finite_differences(paper_rig, q_eq):
    assert_linearisation_matches(paper_rig, np.array(q_eq))


@pytest.mark.slow
@pytest.mark.parametrize('paper_terms', [False, True])
def test_energy_conserved_without_friction(paper_terms):
    cfg = RigConfig.from_file(PAPER, {'plant.paper_inertia_terms': paper_terms})
    x0 = np.array([0.1, 0.4, 2.0, 1.5, -2.0, 3.0])
    assert energy_drift(cfg.rig(), x0, 3.0) < 1e-6


@pytest.mark.unit
def test_mass_matrix_symmetric_positive_definite(paper_rig):
    assert_mass_matrix_spd(paper_rig)


@pytest.mark.unit
def test_paper_motor_cannot_balance_within_its_limit():
    cfg = RigConfig.from_file(PAPER)
    k = cfg.design().k_state
    assert abs(k[1]) * math.radians(5.0) > cfg.rig().voltage_limit


@pytest.mark.slow
def test_balance_from_tilt_holds_within_one_degree():
    cfg = RigConfig.from_file(STRONG)
    x0 = np.array([0.0, math.radians(5.0), math.pi, 0.0, 0.0, 0.0])
    trace = run_configured(cfg, 12.0, x0)
    summary = summarise(trace['t'], trace['x'][:, :3], trace['mode'], cfg.target(),
                        tolerance_deg=1.0, hold_s=10.0)
    assert summary.balanced, summary
    assert set(trace['mode']) == {'balance'}
    assert np.max(np.abs(trace['volts'])) <= cfg.rig().voltage_limit


@pytest.mark.slow
def test_swing_up_from_hanging_rest_to_balance():
    cfg = RigConfig.from_file(STRONG)
    trace = run_configured(cfg, 9.0, cfg.initial_state())
    modes = trace['mode']
    assert modes[0] == 'swing_up' and 'balance' in modes
    caught = int(np.flatnonzero(modes == 'balance')[0])
    assert np.all(modes[caught:] == 'balance')  # caught once, never dropped
    last = trace['t'] >= trace['t'][-1] - 1.0
    errors = np.degrees(np.abs(trace['x'][last, 1:3] - cfg.target()))
    assert errors[:, 0].max() < 2.0 and errors[:, 1].max() < 5.0
