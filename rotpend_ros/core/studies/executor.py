"""Where a study's draws run: in this process, on a local process pool, or on a Dask cluster.

Every study (``score``, ``montecarlo``, ``identify_study``) hands its draws to
:meth:`Executor.map` as independent jobs, each carrying its own seed, and gets the results back
in the jobs' order; a draw's result therefore does not depend on where, in which order or how
often it ran.  On a cluster (``scheduler``: a Dask scheduler's address, ``tcp://HOST:PORT``)
each draw is one task with ``retries``; a worker that dies mid-run loses nothing, since the
scheduler re-runs its tasks elsewhere (the jobs are pure functions of their arguments, so a
re-run gives the same result).  ``dask.distributed`` is imported only when a scheduler is
named: the local paths need nothing beyond the standard library.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import uuid
from concurrent.futures import as_completed, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence, TextIO, TypeVar

#: the environment variable that names a scheduler when ``--scheduler`` does not (Dask's own)
SCHEDULER_ENV = 'DASK_SCHEDULER_ADDRESS'

J = TypeVar('J')
R = TypeVar('R')


class ExecutorError(RuntimeError):
    """The cluster named cannot be reached; the message names its address."""


class Progress:
    """Draws done / total, rate and ETA on a stream, at most every ``interval_s`` and at the end.

    Parameters
    ----------
    name : str
        What is counted (the study's name starts each line).
    total : int
        Number of draws.
    stream : text stream or None
        Where the lines go (None: nowhere).
    interval_s : float
        Shortest time between two lines, s.
    """

    def __init__(self, name: str, total: int, stream: TextIO | None,
                 interval_s: float = 2.0) -> None:
        self.name, self.total, self.stream, self.interval_s = name, total, stream, interval_s
        self.done = 0
        self.start = time.monotonic()
        self._last = -interval_s

    def line(self, now: float) -> str:
        """The progress line at time ``now`` (monotonic, s)."""
        elapsed = max(now - self.start, 1e-9)
        rate = self.done / elapsed
        eta = (self.total - self.done) / rate if rate > 0 else float('inf')
        eta_text = f'{eta:.0f} s' if eta != float('inf') else '-'
        return (f'{self.name}: {self.done}/{self.total} draws, {rate:.2f} draws/s, '
                f'ETA {eta_text} ({elapsed:.0f} s elapsed)')

    def step(self) -> None:
        """Count one draw done; print when due."""
        self.done += 1
        now = time.monotonic()
        if self.stream is not None and (self.done == self.total
                                        or now - self._last >= self.interval_s):
            self._last = now
            print(self.line(now), file=self.stream, flush=True)


@dataclass(frozen=True)
class Executor:
    """How a study runs its draws.

    Attributes
    ----------
    workers : int
        Local processes when no scheduler is named (1: this process, no pool).
    scheduler : str or None
        Address of a Dask scheduler (``tcp://HOST:PORT``); None: the local path.
    retries : int
        Times a cluster re-runs a task whose run raised (a lost worker's tasks are re-run
        besides, as the scheduler's ``allowed-failures`` permits).
    progress : bool
        Report draws done, rate and ETA on stderr.
    connect_timeout_s : float
        Longest wait for the scheduler to answer, s.
    """

    workers: int = 2
    scheduler: str | None = None
    retries: int = 3
    progress: bool = True
    connect_timeout_s: float = 30.0

    def describe(self) -> str:
        """Where the draws run, for a report."""
        if self.scheduler:
            return f'dask {self.scheduler}'
        return f'{self.workers} local process{"es" if self.workers > 1 else ""}'

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], name: str = 'draws') -> list[R]:
        """``[fn(job) for job in jobs]``, run where this executor says.

        ``fn`` must be a module-level function (a cluster's workers import it by name) and pure:
        its result depends on its job alone.
        """
        jobs = list(jobs)
        progress = Progress(name, len(jobs), sys.stderr if self.progress else None)
        if self.scheduler:
            return self._on_cluster(fn, jobs, name, progress)
        if self.workers <= 1 or len(jobs) <= 1:
            results = []
            for job in jobs:
                results.append(fn(job))
                progress.step()
            return results
        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
            return _in_order(len(jobs), ((futures[f], f.result())
                                         for f in _counted(as_completed(futures), progress)))

    def _on_cluster(self, fn: Callable[[J], R], jobs: list[J], name: str,
                    progress: Progress) -> list[R]:
        from distributed import as_completed as dask_completed, Client  # only when asked for
        # Keys of this run alone: the scheduler never hands back another run's results.
        run = f'{name}-{uuid.uuid4().hex[:12]}'
        try:
            client = Client(self.scheduler, timeout=f'{self.connect_timeout_s}s')
        except (OSError, TimeoutError, ValueError) as err:
            raise ExecutorError(f'cannot reach the Dask scheduler {self.scheduler!r} '
                                f'(--scheduler or ${SCHEDULER_ENV}): {err}') from None
        with client:
            futures = client.map(fn, jobs, key=[f'{run}-{i}' for i in range(len(jobs))],
                                 retries=self.retries)
            index = {f.key: i for i, f in enumerate(futures)}
            return _in_order(len(jobs), ((index[f.key], f.result())
                                         for f in _counted(dask_completed(futures), progress)))


def _counted(done: Any, progress: Progress) -> Iterator[Any]:
    """The finished futures of ``done``, each counted on ``progress``."""
    for future in done:
        progress.step()
        yield future


def _in_order(n: int, pairs: Any) -> list[Any]:
    """Results placed by their job's index."""
    results: list[Any] = [None] * n
    for i, result in pairs:
        results[i] = result
    return results


def scheduler_address(given: str | None) -> str | None:
    """The scheduler named on the command line, else by :data:`SCHEDULER_ENV`, else None."""
    return given or os.environ.get(SCHEDULER_ENV) or None


def add_arguments(parser: argparse.ArgumentParser, workers: int = 2) -> None:
    """The options every study takes: ``--workers``, ``--scheduler``, ``--retries``,
    ``--connect-timeout``, ``--no-progress``."""
    group = parser.add_argument_group('where the draws run')
    group.add_argument('--workers', type=int, default=workers,
                       help=f'local processes without a scheduler (default {workers})')
    group.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                       help='run the draws on this Dask scheduler\'s cluster (default: '
                       f'${SCHEDULER_ENV}, else the local processes)')
    group.add_argument('--retries', type=int, default=3,
                       help='times a cluster re-runs a draw that raised (default 3)')
    group.add_argument('--connect-timeout', type=float, default=30.0, metavar='S',
                       help='longest wait for the scheduler to answer, s (default 30)')
    group.add_argument('--no-progress', action='store_true',
                       help='no progress lines (draws done / total, rate, ETA) on stderr')


def from_arguments(args: argparse.Namespace) -> Executor:
    """The executor of a study's parsed :func:`add_arguments` options."""
    return Executor(workers=args.workers, scheduler=scheduler_address(args.scheduler),
                    retries=args.retries, progress=not args.no_progress,
                    connect_timeout_s=args.connect_timeout)
