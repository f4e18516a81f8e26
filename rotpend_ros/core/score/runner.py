"""A benchmark's runs: one case simulated and scored, all cases on a study executor, the
success table."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.control.policy import PolicyController
from rotpend_ros.core.score.cases import Case, case_configs
from rotpend_ros.core.score.disturbed import DisturbedSimulator
from rotpend_ros.core.score.metrics import performance, Performance
from rotpend_ros.core.studies.closed_loop import run_closed_loop
from rotpend_ros.core.studies.executor import Executor


@dataclass
class Outcome:
    """A case's result (the trace only when asked for)."""

    controller: str
    condition: str
    draw: int
    performance: Performance
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


def run_case(case: Case) -> Outcome:
    """Simulate one case from hanging rest and score it (a pure function of the case)."""
    cfg, plant_cfg = case_configs(case.values, case.overrides, case.disturbance, case.seed)
    controller: FastSwitchingController | PolicyController
    if case.policy is not None:
        controller = PolicyController(case.policy, cfg.n_dof,
                                      float(cfg.values['actuator.voltage_limit']),
                                      cfg.timing().command_delay_samples > 0)
    else:
        # The per-sample law on floats (the same commands as the reference, test/test_fast.py).
        controller = FastSwitchingController.from_controller(cfg.controller_core(cfg.rig()))
    controller.enable(True)
    timing = cfg.timing()
    sim = DisturbedSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt, cfg.initial_state(),
                             timing.command_delay_samples, timing.substeps, case.disturbance,
                             case.seed + 1)
    trace = run_closed_loop(sim, controller, case.duration, sim.delivered).arrays()
    perf = performance(trace['t'], trace['x'], trace['volts'], trace['mode'], cfg.target(),
                       cfg.dt)
    return Outcome(case.controller, case.condition, case.draw, perf,
                   trace if case.keep_trace else None)


def run_cases(cases: Sequence[Case], executor: Executor | None = None) -> list[Outcome]:
    """Every case, in order, where ``executor`` says (default: two local processes)."""
    return (executor or Executor()).map(run_case, cases, 'score')


def success_table(outcomes: Sequence[Outcome]) -> dict[str, dict[str, float]]:
    """condition -> controller -> success fraction (nominal included)."""
    table: dict[str, dict[str, list[bool]]] = {}
    for o in outcomes:
        table.setdefault(o.condition, {}).setdefault(o.controller, []).append(
            o.performance.success)
    return {cond: {name: sum(v) / len(v) for name, v in row.items()}
            for cond, row in table.items()}
