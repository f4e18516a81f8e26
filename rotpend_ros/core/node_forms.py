"""The rig and controller forms the nodes run, built from a :class:`RigConfig`.

:func:`node_rig` is what simulator_node simulates (``simulator.compiled``: the compiled
:class:`~rotpend_ros.core.compiled.rig.FastRig` or the reference rig), :func:`node_controller`
what controller_node runs (``controller.compiled``: the float law or the reference controller),
and :func:`run_as_nodes` the two in lockstep in one process (what the DDS test compares the
nodes with).  They sit at the top of the core beside the config, not in compiled/: they choose
between the compiled and the reference forms from the configuration, so they import both and
the config, and neither the compiled forms nor the layers below the config have to know
RigConfig.
"""
from __future__ import annotations

import numpy as np

from rotpend_ros.core.compiled import kernels
from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.compiled.loop import run_closed_loop_fast
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.supervisor import SwitchingController
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.plants.base import Array


def node_rig(cfg: RigConfig) -> Rig:
    """The rig simulator_node simulates: compiled unless ``simulator.compiled`` is false (the
    kernels compiled or loaded from numba's cache now, not in the first sample)."""
    if not cfg.simulator().compiled:
        return cfg.rig()
    kernels.warm_up()
    return FastRig.from_rig(cfg.rig())


def node_controller(cfg: RigConfig) -> SwitchingController:
    """The controller controller_node runs: the float law with the compiled PFL torque unless
    ``controller.compiled`` is false; a planned swing-up is planned now, not on a sample."""
    core = cfg.controller_core()
    core.swing_up.warm_up()
    if not cfg.controller().compiled:
        return core
    kernels.warm_up()
    return FastSwitchingController.from_controller(core)


def run_as_nodes(cfg: RigConfig, duration: float, x0: Array | None = None
                 ) -> dict[str, np.ndarray]:
    """The closed loop simulator_node + controller_node run in lockstep, in one process: the
    same rig and controller forms, enabled from ``x0``; the trace arrays."""
    controller = node_controller(cfg)
    controller.enable(True)
    return run_closed_loop_fast(cfg.plant_simulator(x0, node_rig(cfg)), controller,
                                duration).arrays()
