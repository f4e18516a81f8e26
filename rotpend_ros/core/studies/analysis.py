"""Linear analysis of a configured rig at any equilibrium: what the ``analyze`` tool reports.

The LQR reported is the one the controller runs: the config's discrete design (ZOH at the
sample period, augmented with the previous command when the timing has a one-sample delay),
u_k = -K (x_k - x_eq) - k_u u_(k-1).  The voltage check simulates that linear closed loop from
a tilt of one pendulum; the response is linear in the tilt, so one run per pendulum gives the
largest tilt whose peak command stays within the voltage limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.lqr import LqrDesign, design_lqr, is_controllable
from rotpend_ros.core.plants.base import Array

#: tilt at which the report states the peak command, deg (the balance tests' largest tilt)
REFERENCE_TILT_DEG = 5.0


@dataclass(frozen=True)
class EquilibriumAnalysis:
    """Linear model, LQR and voltage headroom at one equilibrium (units: rad, rad/s, V)."""

    equilibrium: Array
    a: Array
    b: Array
    open_loop: Array
    controllable: bool
    design: LqrDesign | None
    peak_volts_per_rad: Array
    voltage_limit: float
    joint_names: tuple[str, ...]

    def max_tilt_deg(self) -> Array:
        """Largest initial tilt per pendulum the LQR takes within the voltage limit, deg."""
        with np.errstate(divide='ignore'):
            return np.degrees(self.voltage_limit / self.peak_volts_per_rad)

    def warnings(self) -> list[str]:
        """Human-readable problems: uncontrollable, or needing more voltage than the limit."""
        out = []
        if not self.controllable:
            out.append('linearisation is not controllable: no LQR')
        for name, tilt in zip(self.joint_names[1:], self.max_tilt_deg()):
            if tilt < REFERENCE_TILT_DEG:
                out.append(f'design needs more voltage than the {self.voltage_limit:g} V limit: '
                           f'a {REFERENCE_TILT_DEG:g} deg tilt of {name} asks for '
                           f'{REFERENCE_TILT_DEG / tilt * self.voltage_limit:.1f} V '
                           f'(largest tilt within the limit {tilt:.3g} deg)')
        return out

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report; eigenvalues as [re, im] pairs."""
        d = self.design
        n = len(self.equilibrium)
        return {
            'equilibrium': [float(v) for v in self.equilibrium],
            'state': [f'{j} (rad)' for j in self.joint_names]
            + [f'{j} rate (rad/s)' for j in self.joint_names],
            'input': 'command (V)',
            'A': self.a.tolist(), 'B': self.b.tolist(),
            'open_loop_eigenvalues': pairs(self.open_loop),
            'controllable': self.controllable,
            'design': ('discrete LQR, ZOH at dt, one-sample delay compensated: '
                       'u_k = -K (x_k - x_eq) - k_delay u_(k-1)') if d else None,
            'dt': d.dt if d else None,
            'K': d.k_state.tolist() if d else None,
            'k_delay': d.k_delay if d else None,
            'closed_loop_eigenvalues': pairs(d.closed_loop) if d else None,
            'closed_loop_eigenvalues_s': continuous_equivalent(d) if d else None,
            'voltage_limit': self.voltage_limit,
            'max_tilt_deg': {name: float(t) for name, t in
                             zip(self.joint_names[1:], self.max_tilt_deg())},
            'peak_volts_per_deg': {name: float(v) * math.pi / 180.0 for name, v in
                                   zip(self.joint_names[1:], self.peak_volts_per_rad)},
            'warnings': self.warnings(),
            'n_dof': n,
        }


def pairs(values: Array) -> list[list[float]]:
    """Complex numbers as [re, im] pairs, sorted by real part."""
    values = np.asarray(values, dtype=complex)
    values = values[np.lexsort((values.imag, values.real))]
    return [[float(v.real), float(v.imag)] for v in values]


def continuous_equivalent(design: LqrDesign) -> list[list[float]]:
    """Closed-loop poles as s = ln(z) / dt, 1/s; the delay state's pole at z = 0 has no
    s-plane image and is left out."""
    z = design.closed_loop[np.abs(design.closed_loop) > 1e-9].astype(complex)
    return pairs(np.log(z) / design.dt)


def peak_command(design: LqrDesign, x0: Array, duration: float) -> float:
    """Largest ``|u|`` of the linear discrete closed loop from deviation ``x0`` (delay
    included)."""
    x, u_prev, peak = np.asarray(x0, dtype=float), 0.0, 0.0
    for _ in range(int(round(duration / design.dt))):
        u = design.command(x, u_prev)
        peak = max(peak, abs(u))
        # A delay-compensated design applies the previous command over the next interval.
        applied = u_prev if design.k_delay != 0.0 else u
        x = design.a_d @ x + design.b_d[:, 0] * applied
        u_prev = u
    return peak


def analyze(cfg: RigConfig, pendulum_angles: Array, horizon: float = 10.0
            ) -> EquilibriumAnalysis:
    """Linearise the configured rig at rest with the arm at 0 and the given pendulum angles."""
    rig = cfg.rig()
    q_eq = np.concatenate([[0.0], np.asarray(pendulum_angles, dtype=float)])
    a, b = rig.linearise(q_eq)
    controllable = is_controllable(a, b)
    n = rig.n_dof
    design, peaks = None, np.full(n - 1, np.inf)
    if controllable:
        design = design_lqr(rig, q_eq, cfg.q_weights(), cfg.values['controller.r_weight'],
                            cfg.dt, cfg.values['timing.command_delay_samples'])
        peaks = np.array([peak_command(design, np.eye(2 * n)[j], horizon)
                          for j in range(1, n)])
    return EquilibriumAnalysis(q_eq, a, b, np.linalg.eigvals(a), controllable, design, peaks,
                               rig.voltage_limit, rig.plant.joint_names)
