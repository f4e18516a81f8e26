"""Rotary double pendulum with two pendulums side by side on one disc (paper 000).

Pakdeepattarakorn et al., "Dynamic models of a rotary double inverted pendulum system".  Derived
by Lagrange from the mass-centre kinematics (paper eqs 8-12) with the corrections of
the README's ERRATA:

* eq 2 drops the rotation of each rod about the vertical: a rod with transverse inertia J_j
  about its centre of mass also stores 1/2 J_j sin^2(b_j) a_dot^2, so the disc inertia gains
  J_j sin^2(b_j) and m_j l_j^2 becomes m_j l_j^2 + J_j in the a_dot-coupled velocity terms.
  ``paper_inertia_terms = True`` drops it again to reproduce the paper's eqs 17-19; at
  b = 0, pi the term and its gradient vanish, so eqs 26 and 30 hold either way.
* the paper's b > 0 tilts an upright pendulum against positive disc rotation (coupling
  -m l L cos b); the project convention is the opposite, b_project = -b_paper, so here the
  coupling is +m_j l_j L cos(b_j).

q = [a, b1, b2]: disc angle and the two pendulum angles (0 upright, pi hanging).  Each pendulum
pivots on the disc rim about a horizontal radial axis, so its joint rate is b_j_dot itself and
the viscous friction of eq 15 is diagonal.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.plants.base import Array, JointFriction, Plant
from rotpend_ros.core.plants.lagrange import velocity_forces_from_mass_derivatives
from rotpend_ros.core.schema import spec


@dataclass(frozen=True)
class DoubleParallelParams:
    """Physical parameters; defaults are paper 000 Table 1 (SI units, ERRATA)."""

    g: float = field(default=9.8, metadata=spec('gravitational acceleration', 'm/s^2', 0.0, 30.0))
    j0: float = field(default=0.06, metadata=spec(
        'disc inertia about its axis J_0 (rotor included)', 'kg m^2', 1e-6, 10.0))
    j1: float = field(default=0.008, metadata=spec(
        'pendulum 1 inertia about its centre of mass J_1', 'kg m^2', 0.0, 10.0))
    j2: float = field(default=0.002, metadata=spec(
        'pendulum 2 inertia about its centre of mass J_2', 'kg m^2', 0.0, 10.0))
    c0: float = field(default=0.004, metadata=spec('disc viscous friction c_0', 'N m s/rad',
                                                   0.0, 10.0))
    c1: float = field(default=0.0031, metadata=spec('pendulum 1 viscous friction c_1',
                                                    'N m s/rad', 0.0, 10.0))
    c2: float = field(default=0.00088, metadata=spec('pendulum 2 viscous friction c_2',
                                                     'N m s/rad', 0.0, 10.0))
    m1: float = field(default=0.25, metadata=spec('pendulum 1 mass m_1', 'kg', 1e-4, 100.0))
    m2: float = field(default=0.13, metadata=spec('pendulum 2 mass m_2', 'kg', 1e-4, 100.0))
    l1: float = field(default=0.24, metadata=spec(
        'pendulum 1 joint to centre of mass l_1', 'm', 1e-3, 2.0))
    l2: float = field(default=0.13, metadata=spec(
        'pendulum 2 joint to centre of mass l_2', 'm', 1e-3, 2.0))
    disc_radius: float = field(default=0.172, metadata=spec(
        'disc radius L: axis to the pendulum joints', 'm', 1e-3, 2.0))
    disc_coulomb: float = field(default=0.0, metadata=spec(
        'disc Coulomb friction (paper: none)', 'N m', 0.0, 10.0))
    pendulum_coulomb: float = field(default=0.0, metadata=spec(
        'Coulomb friction of each pendulum joint (paper: none)', 'N m', 0.0, 10.0))
    coulomb_smoothing: float = field(default=0.01, metadata=spec(
        'rate scale of the tanh-regularised Coulomb friction', 'rad/s', 1e-5, 10.0))
    paper_inertia_terms: bool = field(default=False, metadata=spec(
        'true: drop the J_j sin^2(b_j) a_dot^2 / 2 rod rotation energy as paper 000 eq 2 does '
        '(reproduces its eqs 17-19); false: physically correct model (ERRATA)'))


class DoubleParallelPlant(Plant):
    """Disc + two independent pendulums; q = [a, b1, b2]."""

    joint_names = ('arm', 'pendulum1', 'pendulum2')

    def __init__(self, p: DoubleParallelParams) -> None:
        self.params = p
        m = np.array([p.m1, p.m2])
        length = np.array([p.l1, p.l2])
        centroidal = np.array([p.j1, p.j2])
        #: disc inertia with both pendulums upright (J_0 + (m_1 + m_2) L^2), kg m^2
        self.disc_inertia = p.j0 + (p.m1 + p.m2) * p.disc_radius ** 2
        #: inertia of each rod about its joint (P22, P33), kg m^2
        self.pendulum_inertia = centroidal + m * length ** 2
        #: disc inertia added per sin^2(b_j) of tilt, kg m^2
        self.tilt_inertia = m * length ** 2 + (0.0 if p.paper_inertia_terms else centroidal)
        #: disc-pendulum coupling m_j l_j L (times cos b_j), kg m^2
        self.coupling = m * length * p.disc_radius
        #: gravity torque amplitude m_j g l_j, N m
        self.weight = m * p.g * length
        self.friction = JointFriction(
            viscous=(p.c0, p.c1, p.c2),
            coulomb=(p.disc_coulomb, p.pendulum_coulomb, p.pendulum_coulomb),
            smoothing=p.coulomb_smoothing)

    def mass_matrix(self, q: Array) -> Array:
        s, c = np.sin(q[1:]), np.cos(q[1:])
        m = np.diag(np.concatenate([[self.disc_inertia + self.tilt_inertia @ (s * s)],
                                    self.pendulum_inertia]))
        m[0, 1:] = m[1:, 0] = self.coupling * c
        return m

    def mass_matrix_derivatives(self, q: Array) -> Array:
        """dM/dq_k for k = 0..2, kg m^2/rad (M does not depend on the disc angle)."""
        dm = np.zeros((3, 3, 3))
        for j in (1, 2):
            b = q[j]
            dm[j, 0, 0] = self.tilt_inertia[j - 1] * np.sin(2.0 * b)
            dm[j, 0, j] = dm[j, j, 0] = -self.coupling[j - 1] * np.sin(b)
        return dm

    def velocity_forces(self, q: Array, qd: Array) -> Array:
        return velocity_forces_from_mass_derivatives(self.mass_matrix_derivatives(q), qd)

    def potential_energy(self, q: Array) -> float:
        return float(self.weight @ np.cos(q[1:]))

    def gravity_forces(self, q: Array) -> Array:
        return np.concatenate([[0.0], -self.weight * np.sin(q[1:])])

    def gravity_stiffness(self, q: Array) -> Array:
        return np.diag(np.concatenate([[0.0], -self.weight * np.cos(q[1:])]))

    def pendulum_energy(self, x: Array, index: int = 1) -> float:
        if index not in (1, 2):
            raise IndexError('the parallel double pendulum has pendulums 1 and 2')
        k = index - 1
        return float(0.5 * self.pendulum_inertia[k] * x[3 + index] ** 2
                     + self.weight[k] * (np.cos(x[index]) - 1.0))

    def energy_input_gain(self, x: Array, index: int) -> float:
        """d(pendulum_energy)/dt per unit disc acceleration, kg m^2 rad/s.

        Row j of the equations, M_jj b_j_dd = -M_j0 a_dd - (gravity, velocity, friction), makes
        the held-disc pendulum energy change at -M_j0 b_j_dot a_dd plus terms that do not depend
        on the disc acceleration: the factor an energy-shaping law multiplies.
        """
        return float(-self.mass_matrix(x[:3])[0, index] * x[3 + index])
