"""A Dask cluster of separate processes on loopback: ``dask scheduler`` and ``dask worker`` as
a user starts them by hand (doc/performance.md), for the tests and the Dask benchmark.

The workers run without a nanny, so a worker killed is gone (nothing restarts it): what a
cluster does when a machine dies mid-study.
"""
from __future__ import annotations

import json
import signal
import socket
import sys
from pathlib import Path
from types import TracebackType
from typing import Any

from rotpend_ros.testing.processes import NodeProcess, ros_env, wait_for


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now (the scheduler binds it next)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


class DaskCluster:
    """A scheduler and ``workers`` single-threaded workers, each its own process.

    Parameters
    ----------
    work : Path
        Directory for the scheduler file and the processes' logs.
    workers : int
        Worker processes started with the scheduler (more with :meth:`add_worker`).
    timeout_s : float
        Longest wait for the scheduler and each worker to come up, s.
    """

    def __init__(self, work: Path, workers: int = 1, timeout_s: float = 60.0) -> None:
        self.work = Path(work)
        self.work.mkdir(parents=True, exist_ok=True)
        self.timeout_s = timeout_s
        self.port = free_port()
        self.address = f'tcp://127.0.0.1:{self.port}'
        self.env = ros_env(None, 0)  # the source tree on the path: workers import rotpend_ros
        self.scheduler_file = self.work / 'scheduler.json'
        self.scheduler: NodeProcess | None = None
        self.workers: list[NodeProcess] = []
        self._initial = workers

    def __enter__(self) -> 'DaskCluster':
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def start(self) -> None:
        """Start the scheduler, then the first workers; wait until all are connected."""
        self.scheduler = NodeProcess(
            [sys.executable, '-m', 'dask', 'scheduler', '--host', '127.0.0.1', '--port',
             str(self.port), '--no-dashboard', '--scheduler-file', str(self.scheduler_file)],
            self.env, self.work / 'scheduler.log')
        if not wait_for(lambda: self.scheduler_file.is_file() or not self.scheduler.running,
                        self.timeout_s, 0.05) or not self.scheduler.running:
            raise RuntimeError('dask scheduler did not start:\n' + self.scheduler.output())
        for _ in range(self._initial):
            self.add_worker()

    def add_worker(self) -> NodeProcess:
        """One more worker process (one thread, no nanny); returns once the scheduler has it."""
        name = f'worker-{len(self.workers)}'
        worker = NodeProcess(
            [sys.executable, '-m', 'dask', 'worker', self.address, '--host', '127.0.0.1',
             '--nthreads', '1', '--no-nanny', '--no-dashboard', '--name', name,
             '--local-directory', str(self.work / name)],
            self.env, self.work / f'{name}.log')
        self.workers.append(worker)
        want = sum(w.running for w in self.workers)
        if not wait_for(lambda: self.connected() >= want or not worker.running,
                        self.timeout_s, 0.1) or not worker.running:
            raise RuntimeError(f'dask {name} did not connect:\n' + worker.output())
        return worker

    def connected(self) -> int:
        """Workers the scheduler counts now (0 when it does not answer)."""
        from distributed import Client
        try:
            with Client(self.address, timeout='5s') as client:
                info: Any = client.scheduler_info(n_workers=-1)
                return len(info['workers'])
        except (OSError, TimeoutError):
            return 0

    def kill_worker(self, index: int = 0) -> None:
        """SIGKILL worker ``index``: it dies mid-task, as a machine that loses power."""
        worker = self.workers[index]
        worker.popen.send_signal(signal.SIGKILL)
        worker.popen.wait(10.0)

    def stop(self) -> None:
        """Stop every worker, then the scheduler (SIGTERM first, then harder)."""
        for worker in self.workers:
            worker.stop(signal.SIGTERM, 10.0)
        if self.scheduler is not None:
            self.scheduler.stop(signal.SIGTERM, 10.0)

    def info(self) -> dict[str, Any]:
        """The scheduler file's contents (address, id)."""
        return json.loads(self.scheduler_file.read_text())
