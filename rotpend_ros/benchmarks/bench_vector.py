"""`bench_vector`: environment steps/s of the vector environment against N single environments.

Per rig and N, the same random actions through :class:`~rotpend_ros.envs.vector.
RotaryPendulumVectorEnv` (the plants stepped by one compiled call) and through N
:class:`~rotpend_ros.envs.rotary.RotaryPendulumEnv` stepped one after the other in a loop (what
``gymnasium.vector.SyncVectorEnv`` does); the figure is sub-environment steps per second of
wall time.  Prints a table, writes JSON and, with ``--results``, doc/results/bench_vector.md.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Callable

import numpy as np

from rotpend_ros.envs import RotaryPendulumEnv, RotaryPendulumVectorEnv
from rotpend_ros import results


def rate(step: Callable[[np.ndarray], None], actions: np.ndarray) -> float:
    """Sub-environment steps per second of ``step`` over ``actions`` (steps x N x 1)."""
    step(actions[0])  # warm-up: first-call compilation and caches outside the timing
    start = time.perf_counter()
    for a in actions[1:]:
        step(a)
    return (len(actions) - 1) * actions.shape[1] / (time.perf_counter() - start)


def measure(rig: str, n: int, steps: int) -> dict[str, float]:
    """Steps/s of the vector environment and of N single ones, balance task, seed 0."""
    kwargs = dict(rig=rig, task='balance', episode_seconds=1e6)  # no resets inside the run
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (steps + 1, n, 1))
    vector = RotaryPendulumVectorEnv(n, **kwargs)
    vector.reset(seed=0)
    singles = [RotaryPendulumEnv(**kwargs) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(seed=i)

    def one_by_one(a: np.ndarray) -> None:
        for env, action in zip(singles, a):
            env.step(action)
    batched = rate(vector.step, actions)
    single = rate(one_by_one, actions)
    return {'vector_steps_per_s': batched, 'single_steps_per_s': single,
            'ratio': batched / single}


def main(argv: list[str] | None = None) -> int:
    """Measure every rig and N; print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rig', action='append', help='rig (repeatable; default furuta and '
                    'double_serial)')
    ap.add_argument('--envs', type=int, action='append', help='N (repeatable; default 1 4 16 '
                    '64)')
    ap.add_argument('--steps', type=int, default=400, help='steps per measurement')
    results.add_arguments(ap, 'bench_vector')
    a = ap.parse_args(argv)
    rows: dict[str, dict[str, Any]] = {}
    lines = [f'{"rig":<16}{"N":>5}{"vector, steps/s":>18}{"N single, steps/s":>20}'
             f'{"ratio":>8}']
    for rig in a.rig or ['furuta', 'double_serial']:
        for n in a.envs or [1, 4, 16, 64]:
            r = measure(rig, n, a.steps)
            rows[f'{rig} N={n}'] = r
            lines.append(f'{rig:<16}{n:>5}{r["vector_steps_per_s"]:>18.0f}'
                         f'{r["single_steps_per_s"]:>20.0f}{r["ratio"]:>8.2f}')
            print(lines[-1], file=sys.stderr, flush=True)
    text = '\n'.join(lines)
    report = {'steps': a.steps, 'rows': rows}
    results.finish(a.out, a.results, 'bench_vector', 'Vector environments (bench_vector)',
                   argv, report, text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
