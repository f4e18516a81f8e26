"""Study harness: a controller and a simulated plant in one process, sample by sample.

For tests, Monte-Carlo studies and paper reproductions; above the simulator and the
controller (it imports both and the config), so neither of them imports the other.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.supervisor import Mode, SwitchingController
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.sim.simulation import PlantSimulator


@dataclass
class Trace:
    """Time series of a closed-loop run (one row per sample)."""

    t: list[float] = field(default_factory=list)
    x: list[Array] = field(default_factory=list)
    measured: list[Array] = field(default_factory=list)
    volts: list[float] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The trace as numpy arrays."""
        return {'t': np.asarray(self.t), 'x': np.asarray(self.x),
                'measured': np.asarray(self.measured), 'volts': np.asarray(self.volts),
                'mode': np.asarray(self.mode)}


def run_closed_loop(sim: PlantSimulator, controller: SwitchingController,
                    duration: float, delivered: Callable[[], bool] | None = None) -> Trace:
    """Sample, control and advance for ``duration`` seconds; returns the trace.

    ``delivered`` (called once per sample) says whether the controller gets the sample; when
    it does not (a host stall), the controller is not called and the plant keeps the last
    command; the next delivered sample first tells the controller how many it missed
    (:meth:`SwitchingController.missed`, as controller_node does from the stamps).  None:
    every sample is delivered.
    """
    trace = Trace()
    volts = 0.0
    unseen = 0
    for _ in range(int(round(duration / sim.dt))):
        s = sim.sample()
        measured = np.concatenate([s.position, s.velocity])
        if delivered is None or delivered():
            if unseen:  # the stamps of the next sample tell a controller what it missed
                controller.missed(unseen)
                unseen = 0
            volts = controller.update(measured, sim.dt)
        else:
            unseen += 1
        trace.t.append(s.t)
        trace.x.append(sim.x.copy())
        trace.measured.append(measured)
        trace.volts.append(volts)
        trace.mode.append(controller.mode.value)
        sim.advance(sim.accept(volts))
        if controller.mode == Mode.FAULT:
            break
    return trace


def run_configured(cfg: RigConfig, duration: float, x0: Array | None = None,
                   plant_rig: Rig | None = None) -> dict[str, np.ndarray]:
    """Enable ``cfg``'s controller (designed on its nominal model) and run it for ``duration``
    seconds against ``plant_rig`` (default: the nominal rig); returns the trace arrays."""
    rig = cfg.rig()
    controller = cfg.controller_core(rig)
    controller.enable(True)
    sim = cfg.plant_simulator(x0, plant_rig or rig)
    return run_closed_loop(sim, controller, duration).arrays()
