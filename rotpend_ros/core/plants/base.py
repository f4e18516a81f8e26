"""The plant interface every rig implements: a rigid multibody model in manipulator form.

    M(q) qdd + c(q, qd) + dV/dq(q) + f(qd) = S tau

q are joint angles in the project convention (arm first, then pendulums; pendulum 0 = upright),
tau is the arm joint torque (N m), S = e_0 selects the actuated arm joint and f is joint
friction (viscous plus regularised Coulomb).  Everything a controller needs -- forward dynamics,
energy, linearisation at any equilibrium -- is derived here from the four model terms, so a plant
module only writes its own M, c, V and dV/dq once.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JointFriction:
    """Joint friction torques, per joint (N m s/rad and N m).

    Coulomb friction ``tc * sign(qd)`` is regularised as ``tc * tanh(qd / smoothing)`` so a
    fixed-step integrator stays stable; with ``smoothing`` small against typical rates
    (0.01 rad/s default) the difference from a true sign is negligible outside stiction.
    """

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    smoothing: float = 0.01

    def __post_init__(self) -> None:
        # Arrays made once: torques() runs four times per integration step.
        object.__setattr__(self, '_viscous', np.asarray(self.viscous, dtype=float))
        object.__setattr__(self, '_coulomb', np.asarray(self.coulomb, dtype=float))

    def torques(self, qd: Array) -> Array:
        """Friction torque opposing motion at joint rates ``qd`` (rad/s), N m."""
        return self._viscous * qd + self._coulomb * np.tanh(qd / self.smoothing)


def solve_small(m: Array, rhs: Array) -> Array:
    """Solve M x = rhs; closed form for 2x2 (np.linalg.solve's overhead dominates there)."""
    if m.shape == (2, 2):
        det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
        return np.array([m[1, 1] * rhs[0] - m[0, 1] * rhs[1],
                         m[0, 0] * rhs[1] - m[1, 0] * rhs[0]]) / det
    return np.linalg.solve(m, rhs)


class Plant(ABC):
    """A rotary pendulum rig without its actuator; input is arm joint torque (N m).

    State vector: ``x = [q, qd]`` with q = [arm, pendulum(s)] in rad and qd in rad/s.
    """

    #: joint names as published on joint_states
    joint_names: tuple[str, ...]
    friction: JointFriction

    @property
    def n_dof(self) -> int:
        """Number of joints (2 or 3)."""
        return len(self.joint_names)

    # --- the model terms each plant writes once -------------------------------------------
    @abstractmethod
    def mass_matrix(self, q: Array) -> Array:
        """Symmetric positive-definite inertia matrix M(q), kg m^2."""

    @abstractmethod
    def velocity_forces(self, q: Array, qd: Array) -> Array:
        """Coriolis and centrifugal generalised forces c(q, qd), N m."""

    @abstractmethod
    def potential_energy(self, q: Array) -> float:
        """Gravitational potential energy V(q), J (zero reference is the plant's choice)."""

    @abstractmethod
    def gravity_forces(self, q: Array) -> Array:
        """Gradient dV/dq, N m."""

    @abstractmethod
    def gravity_stiffness(self, q: Array) -> Array:
        """Hessian d2V/dq2, N m/rad: the gravity part of the linearisation."""

    @abstractmethod
    def pendulum_energy(self, x: Array, index: int = 1) -> float:
        """Energy of pendulum ``index`` as if the arm were held still, J.

        Zero when that pendulum is upright at rest; what energy swing-up regulates.
        """

    # --- derived behaviour -----------------------------------------------------------------
    def input_map(self) -> Array:
        """S: the torque enters at the arm joint only."""
        s = np.zeros(self.n_dof)
        s[0] = 1.0
        return s

    def accelerations(self, q: Array, qd: Array, torque: float,
                      friction: bool = True) -> Array:
        """Joint accelerations qdd (rad/s^2) for arm torque ``torque`` (N m)."""
        rhs = -self.velocity_forces(q, qd) - self.gravity_forces(q)
        rhs[0] += torque
        if friction:
            rhs = rhs - self.friction.torques(qd)
        return solve_small(self.mass_matrix(q), rhs)

    def derivative(self, x: Array, torque: float, friction: bool = True) -> Array:
        """State derivative dx/dt for arm torque ``torque`` (N m)."""
        n = self.n_dof
        q, qd = x[:n], x[n:]
        return np.concatenate([qd, self.accelerations(q, qd, torque, friction)])

    def kinetic_energy(self, q: Array, qd: Array) -> float:
        """Total kinetic energy 1/2 qd' M qd, J."""
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def total_energy(self, x: Array) -> float:
        """Kinetic plus potential energy, J (conserved without friction and input)."""
        n = self.n_dof
        return self.kinetic_energy(x[:n], x[n:]) + self.potential_energy(x[:n])

    def is_equilibrium(self, q_eq: Array, tol: float = 1e-9) -> bool:
        """True where gravity exerts no torque (every rest point with zero input)."""
        return bool(np.all(np.abs(self.gravity_forces(np.asarray(q_eq, float))) < tol))

    def linearise(self, q_eq: Array) -> tuple[Array, Array]:
        """Continuous linear model about rest at ``q_eq`` with torque input.

        At rest the velocity terms are quadratic in qd and vanish, and M'(q) multiplies qdd = 0,
        so the exact Jacobian needs only M, the gravity Hessian and viscous friction
        (Coulomb friction is non-smooth at rest and left out of the linear model).

        Returns
        -------
        A : (2n, 2n) array, B : (2n, 1) array
            dx/dt = A (x - x_eq) + B tau, tau in N m.
        """
        q_eq = np.asarray(q_eq, dtype=float)
        n = self.n_dof
        if not self.is_equilibrium(q_eq, tol=1e-7):
            raise ValueError(f'{q_eq} is not an equilibrium of {type(self).__name__}')
        m_inv = np.linalg.inv(self.mass_matrix(q_eq))
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -m_inv @ self.gravity_stiffness(q_eq)
        a[n:, n:] = -m_inv @ np.diag(self.friction.viscous)
        b = np.zeros((2 * n, 1))
        b[n:, 0] = m_inv @ self.input_map()
        return a, b
