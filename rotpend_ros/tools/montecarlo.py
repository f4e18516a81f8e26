"""`montecarlo`: success rate of swing-up + balance with every plant parameter off by +-20 %."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.compiled.montecarlo import monte_carlo_batched
from rotpend_ros.core.studies import executor as study_executor
from rotpend_ros.core.studies.montecarlo import monte_carlo, success_rate, succeeded


def main(argv: list[str] | None = None) -> int:
    """Run the study, print a table of failures, then one JSON line."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--config', type=Path, default=Path('config/furuta.yaml'))
    ap.add_argument('--draws', type=int, default=50)
    ap.add_argument('--spread', type=float, default=0.2, help='relative, 0.2 = +-20 %%')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--rate', type=float, default=1000.0, help='sample rate, Hz')
    ap.add_argument('--duration', type=float, default=13.0, help='seconds per draw')
    ap.add_argument('--batched', action='store_true',
                    help='all draws stepped together in one process (rotpend_ros.core.compiled): '
                    'the same draws, compiled plants, controllers on floats')
    study_executor.add_arguments(ap)
    a = ap.parse_args(argv)
    executor = study_executor.from_arguments(a)
    if a.batched and executor.scheduler:
        ap.error('--batched steps every draw in this process: it takes no scheduler '
                 f'(--scheduler or ${study_executor.SCHEDULER_ENV})')
    cfg = RigConfig.from_file(a.config, {'timing.sample_rate_hz': a.rate})
    start = time.perf_counter()
    if a.batched:
        results = monte_carlo_batched(cfg, a.draws, a.spread, a.seed, a.duration)
    else:
        try:
            results = monte_carlo(cfg, a.draws, a.spread, a.seed, a.duration, executor)
        except study_executor.ExecutorError as err:
            print(f'montecarlo: {err}', file=sys.stderr)
            return 1
    wall = time.perf_counter() - start
    spec = success_rate(results, 3.0, a.duration)
    eventually = success_rate(results, a.duration - 5.0, a.duration)
    settle = [d.summary.time_to_settle_s for d in results if d.summary.time_to_settle_s]
    for d in results:
        if not succeeded(d, 3.0, a.duration):
            worst = max(d.factors.items(), key=lambda kv: abs(kv[1] - 1.0))
            print(f'draw {d.index:3d}: balance at {d.summary.time_to_balance_s}, settled at '
                  f'{d.summary.time_to_settle_s}, largest error {worst[0]} x{worst[1]:.3f}')
    print(f'{len(results)} draws, +-{a.spread:.0%}: within 2 deg by 3 s and held: {spec:.0%}; '
          f'by {a.duration - 5.0:g} s and held: {eventually:.0%} ({wall:.0f} s wall)')
    print(json.dumps({'draws': len(results), 'spread': a.spread, 'seed': a.seed,
                      'success_rate_3s': spec, 'success_rate_eventually': eventually,
                      'median_settle_s': float(np.median(settle)) if settle else None}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
