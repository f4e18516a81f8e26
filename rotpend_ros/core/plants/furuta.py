"""Single rotary inverted pendulum (Furuta) of paper 001 (Awtar et al., Mechatronics 2002).

Derived by Lagrange from the mass-centre kinematics with the corrections of the README's ERRATA:
eq 14's centripetal term is -m2 l1 l21 sin(a) a_dot^2, the Coriolis term is
+(I2z + m2 l21^2 - I2y) sin(2a) a_dot th_dot, the rotor inertia J adds to the arm inertia and
the motor and arm Coulomb torques add.  Angles: th = arm (CCW from above), a = pendulum (0
upright, positive toward positive arm motion), the paper's alpha = pi/2 - phi.  Pendulum body
axes: x2 the pivot axis, y2 along the rod, z2 transverse (I2y is the small rod-axis inertia).
The product of inertia I2xy is neglected, as in the paper (about 1 % of the coupling).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.plants.base import Array, JointFriction, Plant
from rotpend_ros.core.schema import spec


@dataclass(frozen=True)
class FurutaParams:
    """Physical parameters of the Furuta rig; defaults are paper 001's parameter file."""

    g: float = field(default=9.81, metadata=spec('gravitational acceleration', 'm/s^2', 0.0, 30.0))
    rotor_inertia: float = field(default=4.1e-5, metadata=spec(
        'motor rotor inertia J, added to the arm', 'kg m^2', 0.0, 1.0))
    m1: float = field(default=0.911, metadata=spec('arm mass', 'kg', 0.0, 100.0))
    l11: float = field(default=-0.01, metadata=spec(
        'pivot to arm centre of mass (negative: counterweighted)', 'm', -2.0, 2.0))
    l1: float = field(default=0.210, metadata=spec('arm length, pivot to pendulum pivot', 'm',
                                                   1e-3, 2.0))
    i1z: float = field(default=0.0169, metadata=spec(
        'arm inertia about the vertical through its centre of mass', 'kg m^2', 0.0, 10.0))
    m2: float = field(default=0.1326, metadata=spec('pendulum mass', 'kg', 1e-4, 100.0))
    l21: float = field(default=0.1885, metadata=spec(
        'pendulum pivot to pendulum centre of mass', 'm', 1e-3, 2.0))
    i2x: float = field(default=3.5374e-3, metadata=spec(
        'pendulum inertia about its pivot axis through the centre of mass', 'kg m^2', 0.0, 10.0))
    i2y: float = field(default=0.0, metadata=spec(
        'pendulum inertia about the rod axis (paper sets 0; measured 2.8457e-5)', 'kg m^2',
        0.0, 10.0))
    i2z: float = field(default=3.5430e-3, metadata=spec(
        'pendulum transverse inertia (normal to rod and pivot axis)', 'kg m^2', 0.0, 10.0))
    motor_viscous: float = field(default=0.0, metadata=spec(
        'motor viscous friction B_motor', 'N m s/rad', 0.0, 10.0))
    motor_coulomb: float = field(default=0.0124, metadata=spec(
        'motor Coulomb friction Tf_motor', 'N m', 0.0, 10.0))
    arm_viscous: float = field(default=0.0, metadata=spec(
        'arm viscous friction B_theta', 'N m s/rad', 0.0, 10.0))
    arm_coulomb: float = field(default=0.0368, metadata=spec(
        'arm Coulomb friction Tf_theta (slip ring)', 'N m', 0.0, 10.0))
    pendulum_viscous: float = field(default=2.0e-4, metadata=spec(
        'pendulum viscous friction B_alpha', 'N m s/rad', 0.0, 10.0))
    pendulum_coulomb: float = field(default=1.8e-4, metadata=spec(
        'pendulum Coulomb friction Tf_alpha', 'N m', 0.0, 10.0))
    coulomb_smoothing: float = field(default=0.01, metadata=spec(
        'rate scale of the tanh-regularised Coulomb friction', 'rad/s', 1e-5, 10.0))


class FurutaPlant(Plant):
    """Arm + one pendulum; q = [theta, alpha]."""

    joint_names = ('arm', 'pendulum')

    def __init__(self, p: FurutaParams) -> None:
        self.params = p
        # Grouped constants; c1..c4 are paper 001 eq 17 with the rotor inertia in c1.
        self.arm_inertia = p.rotor_inertia + p.m1 * p.l11 ** 2 + p.i1z
        self.c1 = self.arm_inertia + p.m2 * p.l1 ** 2 + p.i2y
        self.c2 = p.m2 * p.l1 * p.l21
        self.c3 = p.m2 * p.l21 ** 2 + p.i2x
        self.c4 = p.m2 * p.g * p.l21
        # Inertia that the pendulum tilt adds to the arm: (m2 l21^2 + I2z - I2y) sin^2(alpha).
        self.tilt_inertia = p.m2 * p.l21 ** 2 + p.i2z - p.i2y
        self.friction = JointFriction(
            viscous=(p.motor_viscous + p.arm_viscous, p.pendulum_viscous),
            coulomb=(p.motor_coulomb + p.arm_coulomb, p.pendulum_coulomb),
            smoothing=p.coulomb_smoothing)

    def mass_matrix(self, q: Array) -> Array:
        s, c = np.sin(q[1]), np.cos(q[1])
        m12 = self.c2 * c
        return np.array([[self.c1 + self.tilt_inertia * s * s, m12], [m12, self.c3]])

    def velocity_forces(self, q: Array, qd: Array) -> Array:
        s, s2 = np.sin(q[1]), np.sin(2.0 * q[1])
        th_d, a_d = qd
        return np.array([
            self.tilt_inertia * s2 * a_d * th_d - self.c2 * s * a_d * a_d,
            -0.5 * self.tilt_inertia * s2 * th_d * th_d,
        ])

    def potential_energy(self, q: Array) -> float:
        return float(self.c4 * np.cos(q[1]))

    def gravity_forces(self, q: Array) -> Array:
        return np.array([0.0, -self.c4 * np.sin(q[1])])

    def gravity_stiffness(self, q: Array) -> Array:
        return np.array([[0.0, 0.0], [0.0, -self.c4 * np.cos(q[1])]])

    def pendulum_energy(self, x: Array, index: int = 1) -> float:
        if index != 1:
            raise IndexError('the Furuta pendulum has one pendulum (index 1)')
        return float(0.5 * self.c3 * x[3] ** 2 + self.c4 * (np.cos(x[1]) - 1.0))
