"""The equations of motion in regressor form, derived numerically from the plant objects.

Every plant writes ``M(q) qdd + c(q, qd) + dV/dq + f(qd) = S tau`` once, in terms of a few
grouped constants that are attributes of the plant object (``FurutaPlant.c1`` ... ``c4``,
``tilt_inertia``, the friction coefficients).  Each of those terms is linear in them, so with
all grouped constants set to a unit vector the plant's own methods evaluate one column of the
regressor exactly: no equation is typed twice (physics stays in ``core/plants``).  The
actuator's small-signal slopes (``Actuator.gains``) add the input columns, so for the true base
parameters theta the regressor Y satisfies ``Y(q, qd, qdd, V) theta = 0`` (unsaturated).
"""
from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from rotpend_ros.core.model.actuators import DcMotor
from rotpend_ros.core.plants.base import Array, Plant
from rotpend_ros.core.model.rig import Rig

#: attribute path of a friction coefficient: ('friction.viscous', joint) or ('friction.coulomb', j)
Target = tuple[str, int | None]


@dataclass(frozen=True)
class BaseParameter:
    """One base parameter: a grouped constant of the plant (or actuator) the model is linear in.

    Attributes
    ----------
    name : str
        Identifier used in results and messages.
    description : str
        What it is, physically.
    unit : str
        SI unit.
    targets : tuple of Target
        The plant attributes it sets, ``(attribute, index)``; several targets tie them to one
        value (e.g. one Coulomb coefficient shared by both pendulum joints).
    """

    name: str
    description: str
    unit: str
    targets: tuple[Target, ...]


def _p(name: str, description: str, unit: str, *targets: Target) -> BaseParameter:
    return BaseParameter(name, description, unit, tuple(targets))


#: the actuator's input columns: torque per volt and per arm rate (gains() of the actuator)
DRIVE_GAIN = _p('drive_gain', 'arm torque per command volt (K_T K_A, or N K_m / R)', 'N m/V')
DRIVE_DAMPING = _p('drive_damping', 'arm torque per arm rate from back-EMF (DC motor)',
                   'N m s/rad')

MECHANICAL: dict[str, tuple[BaseParameter, ...]] = {
    'furuta': (
        _p('arm_inertia', 'a: arm-axis inertia with the pendulum upright (J + m1 l11^2 + I1z + '
           'm2 l1^2 + I2y)', 'kg m^2', ('c1', None)),
        _p('pendulum_inertia', 'b: pendulum inertia about its pivot (m2 l21^2 + I2x)', 'kg m^2',
           ('c3', None)),
        _p('tilt_inertia', 'c: arm inertia added per sin^2(alpha) (m2 l21^2 + I2z - I2y)',
           'kg m^2', ('tilt_inertia', None)),
        _p('coupling', 'd: arm-pendulum coupling m2 l1 l21', 'kg m^2', ('c2', None)),
        _p('gravity', 'e: pendulum gravity torque amplitude m2 g l21', 'N m', ('c4', None)),
        _p('arm_viscous', 'arm + motor viscous friction', 'N m s/rad', ('friction.viscous', 0)),
        _p('pendulum_viscous', 'pendulum viscous friction', 'N m s/rad',
           ('friction.viscous', 1)),
        _p('arm_coulomb', 'arm + motor Coulomb friction', 'N m', ('friction.coulomb', 0)),
        _p('pendulum_coulomb', 'pendulum Coulomb friction', 'N m', ('friction.coulomb', 1)),
    ),
    'double_parallel': (
        _p('disc_inertia', 'disc inertia with both pendulums upright (J0 + (m1 + m2) L^2)',
           'kg m^2', ('disc_inertia', None)),
        _p('tilt_inertia1', 'disc inertia added per sin^2(b1)', 'kg m^2', ('tilt_inertia', 0)),
        _p('tilt_inertia2', 'disc inertia added per sin^2(b2)', 'kg m^2', ('tilt_inertia', 1)),
        _p('pendulum_inertia1', 'pendulum 1 inertia about its joint (J1 + m1 l1^2)', 'kg m^2',
           ('pendulum_inertia', 0)),
        _p('pendulum_inertia2', 'pendulum 2 inertia about its joint (J2 + m2 l2^2)', 'kg m^2',
           ('pendulum_inertia', 1)),
        _p('coupling1', 'disc-pendulum 1 coupling m1 l1 L', 'kg m^2', ('coupling', 0)),
        _p('coupling2', 'disc-pendulum 2 coupling m2 l2 L', 'kg m^2', ('coupling', 1)),
        _p('gravity1', 'pendulum 1 gravity torque amplitude m1 g l1', 'N m', ('weight', 0)),
        _p('gravity2', 'pendulum 2 gravity torque amplitude m2 g l2', 'N m', ('weight', 1)),
        _p('disc_viscous', 'disc viscous friction c0', 'N m s/rad', ('friction.viscous', 0)),
        _p('pendulum_viscous1', 'pendulum 1 viscous friction c1', 'N m s/rad',
           ('friction.viscous', 1)),
        _p('pendulum_viscous2', 'pendulum 2 viscous friction c2', 'N m s/rad',
           ('friction.viscous', 2)),
        _p('disc_coulomb', 'disc Coulomb friction', 'N m', ('friction.coulomb', 0)),
        _p('pendulum_coulomb', 'Coulomb friction of each pendulum joint (one value)', 'N m',
           ('friction.coulomb', 1), ('friction.coulomb', 2)),
    ),
    'double_serial': (
        _p('arm_inertia', 'arm inertia with both rods upright (J0 + L0^2 (m1 + m2 + mb))',
           'kg m^2', ('arm_inertia', None)),
        _p('k1', 'arm-inner rod coupling (m1 l1 + (m2 + mb) L1) L0', 'kg m^2', ('k1', None)),
        _p('k2', 'inner rod inertia about its joint J1 + m1 l1^2 + (m2 + mb) L1^2', 'kg m^2',
           ('k2', None)),
        _p('k3', 'arm-outer rod coupling m2 l2 L0', 'kg m^2', ('k3', None)),
        _p('k4', 'inner-outer rod coupling m2 l2 L1', 'kg m^2', ('k4', None)),
        _p('k5', 'outer rod inertia about its joint J2 + m2 l2^2', 'kg m^2', ('k5', None)),
        _p('k6', 'inner rod static moment m1 l1 + (m2 + mb) L1', 'kg m', ('k6', None)),
        _p('k7', 'outer rod static moment m2 l2', 'kg m', ('k7', None)),
        _p('arm_viscous', 'arm viscous friction c0', 'N m s/rad', ('friction.viscous', 0)),
        _p('inner_viscous', 'arm-inner rod joint viscous friction c1', 'N m s/rad',
           ('friction.viscous', 1)),
        _p('outer_viscous', 'inner-outer rod joint viscous friction c2', 'N m s/rad',
           ('friction.viscous', 2)),
        _p('arm_coulomb', 'arm Coulomb friction', 'N m', ('friction.coulomb', 0)),
        _p('rod_coulomb', 'Coulomb friction of each rod joint (one value)', 'N m',
           ('friction.coulomb', 1), ('friction.coulomb', 2)),
    ),
}


def plant_type_of(plant: Plant) -> str:
    """The config's plant type name of a plant object."""
    from rotpend_ros.core.config import PLANT_TYPES
    for name, entry in PLANT_TYPES.items():
        if isinstance(plant, entry.make_plant):
            return name
    raise TypeError(f'no regressor form for {type(plant).__name__}')


def base_parameters(rig: Rig) -> tuple[BaseParameter, ...]:
    """The base parameters of a rig: its plant's grouped constants, then the actuator's."""
    mech = MECHANICAL[plant_type_of(rig.plant)]
    return mech + ((DRIVE_GAIN, DRIVE_DAMPING) if isinstance(rig.actuator, DcMotor)
                   else (DRIVE_GAIN,))


def _get(plant: Plant, target: Target) -> float:
    attribute, index = target
    if attribute.startswith('friction.'):
        return float(getattr(plant.friction, attribute.split('.')[1])[index])
    value = getattr(plant, attribute)
    return float(value if index is None else value[index])


def base_values(rig: Rig) -> dict[str, float]:
    """The base parameter values of a rig's model (ties read from their first target)."""
    out = {p.name: _get(rig.plant, p.targets[0]) for p in MECHANICAL[plant_type_of(rig.plant)]}
    per_volt, per_rate = rig.actuator.gains()
    out[DRIVE_GAIN.name] = per_volt
    if DRIVE_DAMPING in base_parameters(rig):
        out[DRIVE_DAMPING.name] = per_rate
    return out


def plant_with(plant: Plant, values: dict[str, float]) -> Plant:
    """A copy of ``plant`` whose grouped constants are the base parameters ``values``.

    Only the attributes the model methods read are replaced; the parameter dataclass (and so
    the plant's own physical-parameter bookkeeping) is left as it was.
    """
    params = {p.name: p for p in MECHANICAL[plant_type_of(plant)]}
    out = copy.copy(plant)
    friction = {'viscous': list(plant.friction.viscous), 'coulomb': list(plant.friction.coulomb)}
    for name, value in values.items():
        if name not in params:
            continue
        for attribute, index in params[name].targets:
            if attribute.startswith('friction.'):
                friction[attribute.split('.')[1]][index] = float(value)
            elif index is None:
                setattr(out, attribute, float(value))
            else:
                array = np.array(getattr(out, attribute), dtype=float)
                array[index] = value
                setattr(out, attribute, array)
    out.friction = dataclasses.replace(plant.friction, viscous=tuple(friction['viscous']),
                                       coulomb=tuple(friction['coulomb']))
    return out


def joint_torques(plant: Plant, q: Array, qd: Array, qdd: Array) -> Array:
    """Inverse dynamics M qdd + c + dV/dq + f of the plant's own methods, N m."""
    return (plant.mass_matrix(q) @ qdd + plant.velocity_forces(q, qd) + plant.gravity_forces(q)
            + plant.friction.torques(qd))


def regressor(rig: Rig, q: Array, qd: Array, qdd: Array, volts: Array) -> Array:
    """Y with ``Y @ theta = 0`` for the rig's base parameters theta (``base_parameters``).

    Parameters
    ----------
    rig : Rig
        Supplies the plant type, the Coulomb smoothing and the actuator type.
    q, qd, qdd : (N, n) arrays
        Joint angles (rad), rates (rad/s), accelerations (rad/s^2).
    volts : (N,) array
        Command acting at each sample, V.

    Returns
    -------
    (N, n, p) array
        ``Y[k, j, i]``: the coefficient of base parameter i in joint j's equation at sample k.
    """
    params = base_parameters(rig)
    mech = MECHANICAL[plant_type_of(rig.plant)]
    q, qd, qdd = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, qd, qdd))
    volts = np.atleast_1d(np.asarray(volts, dtype=float))
    n_samples, n = q.shape
    zero = {p.name: 0.0 for p in mech}
    y = np.zeros((n_samples, n, len(params)))
    for i, p in enumerate(mech):
        unit_plant = plant_with(rig.plant, {**zero, p.name: 1.0})
        for k in range(n_samples):
            y[k, :, i] = joint_torques(unit_plant, q[k], qd[k], qdd[k])
    # S tau = S (gain V + damping w): the input columns carry a minus sign.
    y[:, 0, len(mech)] = -volts
    if len(params) > len(mech) + 1:
        y[:, 0, len(mech) + 1] = -qd[:, 0]
    return y
