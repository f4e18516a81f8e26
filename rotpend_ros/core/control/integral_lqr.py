"""Balance LQR with integral action on the arm: the arm returns to its zero against friction.

A proportional LQR holds the arm against Coulomb friction only where its arm stiffness
exceeds the friction torque, so the arm parks degrees away from its reference (the
proportional design: -10 deg 3 s after the catch).  Integrating the arm error removes that
offset.  The integral state is one more row of the (delay-augmented) discrete design model,
so one Riccati solve gives all gains: z_(k+1) = z_k + dt (th_k - th_ref).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotpend_ros.core.control.lqr import LqrDesign, LqrDesignError, design_lqr, solve_dlqr
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig


@dataclass
class IntegralLqr:
    """u_k = -K_x e_k - K_u u_(k-1) - K_i z_k, with z the integral of the arm error (rad s).

    Offers what the supervisor and the observer use of an :class:`LqrDesign` (``command``,
    ``a_d``, ``b_d``, ``dt``, ``k_state``) plus :meth:`reset` at each catch.

    Attributes
    ----------
    base : LqrDesign
        The design without the integrator (its model, and the delay gain when it has none).
    k_state : (2n,) array
        State gain, V per state unit.
    k_delay : float
        Gain on the previous command.
    k_integral : float
        Gain on the arm error integral, V / (rad s).
    integral_limit : float
        Anti-windup: ``|z|`` stays below this, rad s.
    closed_loop : array
        Eigenvalues of the augmented closed loop.
    """

    base: LqrDesign
    k_state: Array
    k_delay: float
    k_integral: float
    integral_limit: float
    closed_loop: Array
    integral: float = field(default=0.0)

    @property
    def a_d(self) -> Array:
        """ZOH state matrix of the design model."""
        return self.base.a_d

    @property
    def b_d(self) -> Array:
        """ZOH input matrix of the design model (per volt)."""
        return self.base.b_d

    @property
    def dt(self) -> float:
        """Design sample period, s."""
        return self.base.dt

    def reset(self) -> None:
        """Forget the integral (called at each catch)."""
        self.integral = 0.0

    def command(self, error: Array, previous_command: float) -> float:
        """Balance command (V) for state error ``error``; advances the integral one sample."""
        volts = float(-self.k_state @ error - self.k_delay * previous_command
                      - self.k_integral * self.integral)
        self.integral = float(np.clip(self.integral + self.dt * error[0],
                                      -self.integral_limit, self.integral_limit))
        return volts


def design_integral_lqr(rig: Rig, q_eq: Array, q_weights: Array, r_weight: float, dt: float,
                        delay_samples: int, integral_weight: float,
                        integral_limit: float = 1.0) -> IntegralLqr:
    """Discrete LQR on the model augmented with the previous command (when ``delay_samples``
    is 1) and the arm error integral, weighted ``integral_weight`` (1/(rad s)^2 in the units
    of ``q_weights``).

    Raises
    ------
    LqrDesignError
        As :func:`design_lqr`, or a non-positive ``integral_weight``.
    """
    if not (np.isfinite(integral_weight) and integral_weight > 0):
        raise LqrDesignError(f'arm integral weight must be positive, got {integral_weight}')
    base = design_lqr(rig, q_eq, q_weights, r_weight, dt, delay_samples)
    a_d, b_d = base.a_d, base.b_d
    n2 = a_d.shape[0]
    m = n2 + (1 if delay_samples else 0)
    # Rows: state (n2), [previous command], integral.
    a = np.zeros((m + 1, m + 1))
    b = np.zeros((m + 1, 1))
    if delay_samples:
        a[:n2, :n2], a[:n2, n2:n2 + 1] = a_d, b_d
        b[n2, 0] = 1.0
    else:
        a[:n2, :n2], b[:n2] = a_d, b_d
    a[m, 0], a[m, m] = dt, 1.0
    q = np.zeros((m + 1, m + 1))
    q[:n2, :n2] = np.diag(np.asarray(q_weights, dtype=float))
    q[m, m] = integral_weight
    k, eig = solve_dlqr(a, b, q, r_weight, 'integral LQR')
    return IntegralLqr(base=base, k_state=k[:n2], k_delay=float(k[n2]) if delay_samples else 0.0,
                       k_integral=float(k[m]), integral_limit=integral_limit,
                       closed_loop=np.asarray(eig))
