"""Checks shared by the plant tests: linearisation, energy, mass matrix (analytic answers), and
by the controller tests: a float controller against its reference."""
from __future__ import annotations

import numpy as np
import pytest

from rotpend_ros.core.model.integrate import integrate
from rotpend_ros.core.model.rig import Rig


def central_difference_jacobians(rig: Rig, x_eq: np.ndarray, step: float = 1e-6
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """d(dx/dt)/dx and d(dx/dt)/dV of the nonlinear volts-input model, by central differences."""
    n = len(x_eq)
    a = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        a[:, i] = (rig.derivative(x_eq + e, 0.0) - rig.derivative(x_eq - e, 0.0)) / (2 * step)
    b = (rig.derivative(x_eq, step) - rig.derivative(x_eq, -step)) / (2 * step)
    return a, b[:, None]


def assert_linearisation_matches(rig: Rig, q_eq: np.ndarray) -> None:
    """The analytic linear model equals the finite-difference Jacobian of the full model."""
    x_eq = np.concatenate([q_eq, np.zeros(len(q_eq))])
    a, b = rig.linearise(q_eq)
    a_fd, b_fd = central_difference_jacobians(rig, x_eq)
    np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-6 * np.abs(b).max())


def energy_drift(rig: Rig, x0: np.ndarray, duration: float, dt: float = 1e-3) -> float:
    """Largest |E(t) - E(0)| relative to the potential-energy scale, friction and input off."""
    plant = rig.plant
    n = plant.n_dof
    scale = max(abs(plant.potential_energy(np.zeros(n)) - plant.potential_energy(x0[:n])),
                plant.total_energy(x0) - plant.potential_energy(x0[:n]), 1e-3)
    x, e0, worst = np.array(x0, float), plant.total_energy(x0), 0.0
    for _ in range(int(round(duration / dt))):
        x = integrate(lambda s: plant.derivative(s, 0.0, friction=False), x, dt)
        worst = max(worst, abs(plant.total_energy(x) - e0))
    return worst / scale


def assert_mass_matrix_spd(rig: Rig, seed: int = 3, count: int = 200) -> None:
    """M(q) is symmetric positive definite at random configurations."""
    rng = np.random.default_rng(seed)
    for q in rng.uniform(-2 * np.pi, 2 * np.pi, (count, rig.n_dof)):
        m = rig.plant.mass_matrix(q)
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(m).min() > 0.0


def assert_fast_law_commands_as_the_reference(reference, fast, measured: np.ndarray,
                                              dt: float) -> None:
    """Both controllers, enabled afresh, give the same command, mode and swing-up phase on
    every sample of ``measured`` (the reference's own run)."""
    for c in (reference, fast):
        c.enable(True)
    for x in measured:
        want = reference.update(x, dt)
        assert fast.update(x, dt) == pytest.approx(want, rel=1e-9, abs=1e-9)
        assert fast.mode == reference.mode
        assert fast.swing_up.phase == reference.swing_up.phase
