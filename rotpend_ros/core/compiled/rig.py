"""A :class:`~rotpend_ros.core.model.rig.Rig` whose plant evaluations run in compiled kernels.

:func:`pack` reads the grouped constants of a reference plant and actuator into the parameter
vector of :mod:`rotpend_ros.core.compiled.kernels`; :class:`FastRig` is a drop-in Rig (the
PlantSimulator, controllers and analysis take it unchanged) whose ``derivative`` and ``step``
are the kernels'.  Everything else (linearise, energies) stays the reference plant's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.model.actuators import CurrentAmplifier, DcMotor
from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.plants.double_parallel import DoubleParallelPlant
from rotpend_ros.core.plants.double_serial import DoubleSerialPlant
from rotpend_ros.core.plants.furuta import FurutaPlant
from rotpend_ros.core.model.rig import Rig


def plant_kind(rig: Rig) -> int:
    """Kernel number of ``rig``'s plant; TypeError for a plant without a kernel."""
    for cls, kind in ((FurutaPlant, kernels.FURUTA), (DoubleParallelPlant, kernels.PARALLEL),
                      (DoubleSerialPlant, kernels.SERIAL)):
        if isinstance(rig.plant, cls):
            return kind
    raise TypeError(f'no compiled kernel for plant {type(rig.plant).__name__}')


def pack(rig: Rig) -> Array:
    """The kernels' parameter vector for ``rig`` (layout: kernels module docstring)."""
    kind = plant_kind(rig)
    plant, act = rig.plant, rig.actuator
    p = np.zeros(kernels.N_PARAMS)
    p[0] = rig.voltage_limit
    if isinstance(act, CurrentAmplifier):
        p[1:5] = act.params.k_t, act.params.k_a, 0.0, act.params.current_limit
    elif isinstance(act, DcMotor):
        a = act.params
        # tau = N K_m (V - N K_b w) / R: no current limit in the reference model.
        p[1:5] = a.gear_ratio * a.k_m, 1.0 / a.resistance, \
            -a.gear_ratio * a.k_b / a.resistance, math.inf
    else:
        raise TypeError(f'no compiled kernel for actuator {type(act).__name__}')
    n = plant.n_dof
    fr = plant.friction
    p[5] = fr.smoothing
    p[6:6 + n] = fr.viscous
    p[9:9 + n] = fr.coulomb
    rate_map = np.eye(3)
    if kind == kernels.SERIAL:
        rate_map[:, :] = np.asarray(fr.rate_map, dtype=float)
    p[12:21] = rate_map.ravel()
    c = kernels.PLANT
    if kind == kernels.FURUTA:
        p[c:c + 5] = plant.c1, plant.tilt_inertia, plant.c2, plant.c3, plant.c4
    elif kind == kernels.PARALLEL:
        p[c] = plant.disc_inertia
        p[c + 1:c + 3] = plant.tilt_inertia
        p[c + 3:c + 5] = plant.pendulum_inertia
        p[c + 5:c + 7] = plant.coupling
        p[c + 7:c + 9] = plant.weight
    else:
        g = plant.params.g
        p[c:c + 8] = (plant.arm_inertia, plant.k1, plant.k2, plant.k3, plant.k4, plant.k5,
                      g * plant.k6, g * plant.k7)
    return p


@dataclass
class FastRig(Rig):
    """Rig with compiled ``derivative`` and ``step`` (same results as the reference to 1e-12)."""

    kind: int = field(init=False)
    packed: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.kind = plant_kind(self)
        self.packed = pack(self)

    @classmethod
    def from_rig(cls, rig: Rig) -> 'FastRig':
        """The fast form of a reference rig (same plant and actuator objects)."""
        return cls(rig.plant, rig.actuator, rig.voltage_limit)

    def derivative(self, x: Array, volts: float, friction: bool = True) -> Array:
        x = np.asarray(x, dtype=float)
        torque = kernels.arm_torque(self.packed, float(volts), float(x[self.n_dof]))
        return kernels.derivative(self.kind, self.packed, x, torque, friction)

    def step(self, x: Array, volts: float, dt: float, substeps: int = 1) -> Array:
        return kernels.integrate(self.kind, self.packed, np.asarray(x, dtype=float),
                                 float(volts), float(dt), int(substeps))

    def energy_and_gain(self, x: Array, index: int) -> tuple[float, float]:
        """The plant's ``pendulum_energy(x, index)`` (J) and ``energy_input_gain(x, index)``
        (kg m^2 rad/s), compiled."""
        return kernels.pendulum_energy(self.kind, self.packed, np.asarray(x, dtype=float),
                                       int(index))

    def torque_for_arm_acceleration(self, x: Array, arm_acceleration: float) -> float:
        """Arm torque (N m) that gives the arm ``arm_acceleration`` (rad/s^2) at ``x``."""
        return kernels.torque_for_arm_acceleration(self.kind, self.packed,
                                                   np.asarray(x, dtype=float),
                                                   float(arm_acceleration))
