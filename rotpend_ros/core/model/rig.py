"""A rig: plant + actuator + voltage limit, with the volts-input model every node uses."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotpend_ros.core.model.actuators import Actuator
from rotpend_ros.core.model.integrate import integrate
from rotpend_ros.core.plants.base import Array, Plant


@dataclass
class Rig:
    """The physical system as a controller sees it: volts in, joint states out.

    Attributes
    ----------
    plant : Plant
        Mechanics with torque input.
    actuator : Actuator
        Volts to torque.
    voltage_limit : float
        Largest command magnitude the amplifier accepts, V; commands are clamped to it.
    """

    plant: Plant
    actuator: Actuator
    voltage_limit: float

    @property
    def n_dof(self) -> int:
        """Number of joints."""
        return self.plant.n_dof

    def clamp(self, volts: float) -> float:
        """Command clamped to the voltage limit (V)."""
        # min/max, not np.clip: this runs four times per RK4 step on a scalar.
        return max(-self.voltage_limit, min(self.voltage_limit, float(volts)))

    def torque(self, x: Array, volts: float) -> float:
        """Arm torque (N m) for command ``volts`` at state ``x`` (clamped first)."""
        return self.actuator.torque(self.clamp(volts), float(x[self.n_dof]))

    def derivative(self, x: Array, volts: float, friction: bool = True) -> Array:
        """dx/dt with the command in volts."""
        return self.plant.derivative(x, self.torque(x, volts), friction)

    def step(self, x: Array, volts: float, dt: float, substeps: int = 1) -> Array:
        """State after ``dt`` seconds with ``volts`` held (RK4, ``substeps`` sub-steps)."""
        return integrate(lambda s: self.derivative(s, volts), x, dt, substeps)

    def linearise(self, q_eq: Array) -> tuple[Array, Array]:
        """Continuous linear model about rest at ``q_eq`` with the command in volts.

        Returns
        -------
        A : (2n, 2n) array, B : (2n, 1) array
            dx/dt = A (x - x_eq) + B V.  The actuator's back-EMF slope adds arm damping.
        """
        a, b = self.plant.linearise(q_eq)
        per_volt, per_rate = self.actuator.gains()
        a = a + b * per_rate @ self._arm_rate_selector()
        return a, b * per_volt

    def _arm_rate_selector(self) -> Array:
        sel = np.zeros((1, 2 * self.n_dof))
        sel[0, self.n_dof] = 1.0
        return sel
