"""Serial rotary double pendulum: arm, inner rod, outer rod (paper 002).

Fu et al., "The control strength quantification analysis of outer pendulum rod for double
inverted pendulum" (2019).  Rows 2-3 of the paper's M, C, G and its constants k1..k7 (eq 2) are
used as printed; the arm row, which the paper replaces by [1 0 0] (u = arm angular
acceleration, servo-driven arm), is the full Lagrangian row of the README's ERRATA so a motor can
drive the arm:

    M00 = J0 + L0^2 (m1 + m2 + mb) + k2 sin^2 th1 + k5 sin^2 th2 + 2 k4 sin th1 sin th2,
    M01 = k1 cos th1,  M02 = k3 cos th2,  M12 = k4 cos(th1 - th2).

Rod angles are absolute from the upward vertical (0 upright, pi hanging), positive toward
positive arm motion (project convention, as in the paper).  The rods are thin (no inertia about
their own axes); the encoder between the rods is a point mass mb at the end of the inner rod.
Joint friction acts on the relative joint rates: c1 on th1_dot (arm-inner joint, whose axis is
horizontal and turns with the arm) and c2 on th2_dot - th1_dot (inner-outer joint).

The paper's acceleration-input form is kept as :meth:`DoubleSerialPlant.rod_accelerations`
and :meth:`DoubleSerialPlant.control_strength` (eq 3, K_u2, and K of the decoupled outer-rod
equation), used by the K_u2 analysis and by the swing-up planner.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.plants.base import Array, JointFriction, Plant
from rotpend_ros.core.plants.lagrange import velocity_forces_from_mass_derivatives
from rotpend_ros.core.schema import spec

#: relative joint rates from absolute ones: [arm, inner joint, outer joint] = T qd
RELATIVE_RATES = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 1.0]])


@dataclass(frozen=True)
class RelativeJointFriction(JointFriction):
    """Friction at joints whose rates are ``rate_map @ qd``; torques map back by its transpose."""

    rate_map: tuple[tuple[float, ...], ...] = ()

    @functools.cached_property
    def _map(self) -> Array:
        # Converted once: torques() runs at every integrator stage.
        return np.asarray(self.rate_map, dtype=float)

    def torques(self, qd: Array) -> Array:
        t = self._map
        return t.T @ super().torques(t @ np.asarray(qd, dtype=float))

    def damping_matrix(self) -> Array:
        t = self._map
        return t.T @ np.diag(self.viscous) @ t


@dataclass(frozen=True)
class DoubleSerialParams:
    """Physical parameters.  Paper 002 gives none (its ref. [11] has them): every default is an
    ASSUMED plausible lab rig (see config/double_serial.yaml)."""

    g: float = field(default=9.81, metadata=spec('gravitational acceleration', 'm/s^2',
                                                 0.0, 30.0))
    j0: float = field(default=4.0e-3, metadata=spec(
        'arm inertia about the vertical axis (hub, rotor, arm itself)', 'kg m^2', 1e-7, 10.0))
    l0: float = field(default=0.20, metadata=spec(
        'arm length L0: axis to the inner rod joint', 'm', 1e-3, 2.0))
    m1: float = field(default=0.10, metadata=spec('inner rod mass m1', 'kg', 1e-4, 100.0))
    l1: float = field(default=0.15, metadata=spec(
        'inner joint to inner rod centre of mass l1', 'm', 0.0, 2.0))
    link1: float = field(default=0.30, metadata=spec(
        'inner rod length L1: inner joint to outer joint', 'm', 1e-3, 2.0))
    j1: float = field(default=7.5e-4, metadata=spec(
        'inner rod inertia about its centre of mass J1', 'kg m^2', 0.0, 10.0))
    m2: float = field(default=0.08, metadata=spec('outer rod mass m2', 'kg', 1e-4, 100.0))
    l2: float = field(default=0.15, metadata=spec(
        'outer joint to outer rod centre of mass l2', 'm', 1e-3, 2.0))
    j2: float = field(default=6.0e-4, metadata=spec(
        'outer rod inertia about its centre of mass J2', 'kg m^2', 0.0, 10.0))
    mb: float = field(default=0.05, metadata=spec(
        'encoder mass mb at the outer joint', 'kg', 0.0, 100.0))
    c0: float = field(default=1.0e-3, metadata=spec('arm viscous friction', 'N m s/rad',
                                                    0.0, 10.0))
    c1: float = field(default=1.0e-4, metadata=spec(
        'arm-inner rod joint viscous friction c1', 'N m s/rad', 0.0, 10.0))
    c2: float = field(default=1.0e-4, metadata=spec(
        'inner-outer rod joint viscous friction c2', 'N m s/rad', 0.0, 10.0))
    arm_coulomb: float = field(default=0.0, metadata=spec('arm Coulomb friction', 'N m',
                                                          0.0, 10.0))
    rod_coulomb: float = field(default=0.0, metadata=spec(
        'Coulomb friction of each rod joint', 'N m', 0.0, 10.0))
    coulomb_smoothing: float = field(default=0.01, metadata=spec(
        'rate scale of the tanh-regularised Coulomb friction', 'rad/s', 1e-5, 10.0))


class DoubleSerialPlant(Plant):
    """Arm + inner rod + outer rod; q = [th0, th1, th2] (rod angles absolute)."""

    joint_names = ('arm', 'pendulum1', 'pendulum2')

    def __init__(self, p: DoubleSerialParams) -> None:
        self.params = p
        outer = p.m2 + p.mb  # what rides at the end of the inner rod
        # Paper 002 eq 2.
        self.k1 = (p.m1 * p.l1 + outer * p.link1) * p.l0
        self.k2 = p.j1 + p.m1 * p.l1 ** 2 + outer * p.link1 ** 2
        self.k3 = p.m2 * p.l2 * p.l0
        self.k4 = p.m2 * p.l2 * p.link1
        self.k5 = p.j2 + p.m2 * p.l2 ** 2
        self.k6 = p.m1 * p.l1 + outer * p.link1
        self.k7 = p.m2 * p.l2
        #: arm inertia with both rods upright, kg m^2
        self.arm_inertia = p.j0 + p.l0 ** 2 * (p.m1 + p.m2 + p.mb)
        self.friction = RelativeJointFriction(
            viscous=(p.c0, p.c1, p.c2), coulomb=(p.arm_coulomb, p.rod_coulomb, p.rod_coulomb),
            smoothing=p.coulomb_smoothing,
            rate_map=tuple(tuple(row) for row in RELATIVE_RATES))

    def mass_matrix(self, q: Array) -> Array:
        s1, s2, c1, c2 = np.sin(q[1]), np.sin(q[2]), np.cos(q[1]), np.cos(q[2])
        m00 = (self.arm_inertia + self.k2 * s1 * s1 + self.k5 * s2 * s2
               + 2.0 * self.k4 * s1 * s2)
        m01, m02 = self.k1 * c1, self.k3 * c2
        m12 = self.k4 * np.cos(q[1] - q[2])
        return np.array([[m00, m01, m02], [m01, self.k2, m12], [m02, m12, self.k5]])

    def mass_matrix_derivatives(self, q: Array) -> Array:
        """dM/dq_k for k = 0..2, kg m^2/rad (M does not depend on the arm angle)."""
        s1, s2, c1, c2 = np.sin(q[1]), np.sin(q[2]), np.cos(q[1]), np.cos(q[2])
        s12 = np.sin(q[1] - q[2])
        dm = np.zeros((3, 3, 3))
        dm[1, 0, 0] = self.k2 * np.sin(2.0 * q[1]) + 2.0 * self.k4 * c1 * s2
        dm[1, 0, 1] = dm[1, 1, 0] = -self.k1 * s1
        dm[1, 1, 2] = dm[1, 2, 1] = -self.k4 * s12
        dm[2, 0, 0] = self.k5 * np.sin(2.0 * q[2]) + 2.0 * self.k4 * s1 * c2
        dm[2, 0, 2] = dm[2, 2, 0] = -self.k3 * s2
        dm[2, 1, 2] = dm[2, 2, 1] = self.k4 * s12
        return dm

    def velocity_forces(self, q: Array, qd: Array) -> Array:
        return velocity_forces_from_mass_derivatives(self.mass_matrix_derivatives(q), qd)

    def potential_energy(self, q: Array) -> float:
        return float(self.params.g * (self.k6 * np.cos(q[1]) + self.k7 * np.cos(q[2])))

    def gravity_forces(self, q: Array) -> Array:
        g = self.params.g
        return np.array([0.0, -g * self.k6 * np.sin(q[1]), -g * self.k7 * np.sin(q[2])])

    def gravity_stiffness(self, q: Array) -> Array:
        g = self.params.g
        return np.diag([0.0, -g * self.k6 * np.cos(q[1]), -g * self.k7 * np.cos(q[2])])

    def pendulum_energy(self, x: Array, index: int = 1) -> float:
        """Rod energy with the arm held still, zero upright at rest, J.

        ``index = 1``: both rods together (what a swing-up of the pair regulates);
        ``index = 2``: the outer rod alone with the inner rod also held.
        """
        q, qd = x[:3], x[3:]
        g = self.params.g
        if index == 1:
            kinetic = 0.5 * qd[1:] @ self.mass_matrix(q)[1:, 1:] @ qd[1:]
            return float(kinetic + g * (self.k6 * (np.cos(q[1]) - 1.0)
                                        + self.k7 * (np.cos(q[2]) - 1.0)))
        if index == 2:
            return float(0.5 * self.k5 * qd[2] ** 2 + g * self.k7 * (np.cos(q[2]) - 1.0))
        raise IndexError('the serial double pendulum has pendulums 1 and 2')

    # --- paper 002's acceleration-input form ----------------------------------------------
    def rod_accelerations(self, q: Array, qd: Array, arm_acceleration: float,
                          friction: bool = True) -> Array:
        """Rod accelerations (rad/s^2) when the arm is driven at ``arm_acceleration`` (rad/s^2).

        Rows 2-3 of paper 002 eq 1 with u = th0_ddot: the arm's own dynamics drop out.
        """
        h = self.velocity_forces(q, qd) + self.gravity_forces(q)
        if friction:
            h = h + self.friction.torques(qd)
        m = self.mass_matrix(q)
        return np.linalg.solve(m[1:, 1:], -m[1:, 0] * arm_acceleration - h[1:])

    def acceleration_input_derivative(self, x: Array, arm_acceleration: float,
                                      friction: bool = True) -> Array:
        """dx/dt of the acceleration-input model (the paper's F = [u 0 0])."""
        q, qd = x[:3], x[3:]
        return np.concatenate([qd, [arm_acceleration],
                               self.rod_accelerations(q, qd, arm_acceleration, friction)])

    def control_strength(self, th1: Array | float, th2: Array | float
                         ) -> tuple[Array, Array]:
        """Paper 002 eq 3 and the K of the decoupled outer-rod equation.

        Returns
        -------
        k_u2 : array
            K_u2 = k1 k4 cos th1 cos(th1 - th2) - k2 k3 cos th2, kg^2 m^4.
        k : array
            K = 1 / (k2 k5 - k4^2 cos^2(th1 - th2)), 1/(kg^2 m^4).  The outer rod's
            acceleration responds to the arm acceleration u as d th2_ddot / d u = K K_u2.
        """
        th1, th2 = np.asarray(th1, dtype=float), np.asarray(th2, dtype=float)
        k_u2 = (self.k1 * self.k4 * np.cos(th1) * np.cos(th1 - th2)
                - self.k2 * self.k3 * np.cos(th2))
        k = 1.0 / (self.k2 * self.k5 - self.k4 ** 2 * np.cos(th1 - th2) ** 2)
        return k_u2, k

    def energy_input_gain(self, x: Array, index: int = 1) -> float:
        """d(pendulum_energy(x, index))/dt per unit arm acceleration, kg m^2 rad/s.

        For the two-rod energy the rod rows M_r0 th0_dd + M_rr qdd_r + ... = 0 and the
        skew-symmetry of the rod Coriolis terms leave dE/dt = -(M_0r . qd_r) th0_dd + terms
        without th0_dd.
        """
        m = self.mass_matrix(x[:3])
        if index == 1:
            return float(-m[0, 1:] @ x[4:])
        if index == 2:
            return float(-m[0, 2] * x[5])
        raise IndexError('the serial double pendulum has pendulums 1 and 2')
