"""The one process harness: child processes, their environment, the ROS domain id, waiting.

Starts the installed executables (or ``python -m`` modules of the source tree) as processes,
the way `ros2 run` does.  A rig's processes are started by testing/emulated_rig.EmulatedRig on
top of these; the observer node that records their topics is testing/observer.Recorder.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, IO, Mapping, Sequence

from rotpend_ros.ros.paths import SOURCE_ROOT

PACKAGE = 'rotpend_ros'


def site_packages(install: Path) -> Path:
    """The package's Python path inside a colcon install tree."""
    version = f'python{sys.version_info.major}.{sys.version_info.minor}'
    return install / PACKAGE / 'lib' / version / 'site-packages'


def executable(install: Path, name: str) -> Path:
    """install/rotpend_ros/lib/rotpend_ros/<name>: what `ros2 run rotpend_ros <name>` starts."""
    path = install / PACKAGE / 'lib' / PACKAGE / name
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: build with colcon first (make build)')
    return path


def installed_config(install: Path, plant: str) -> Path:
    """share/rotpend_ros/config/<plant>.yaml of an install tree."""
    path = install / PACKAGE / 'share' / PACKAGE / 'config' / f'{plant}.yaml'
    if not path.exists():
        raise FileNotFoundError(f'no installed config {path}')
    return path


def domain_id_for(index: int = 0) -> int:
    """A ROS domain id of this process's own, 1..200: the ``index``-th of this pid (each
    test of a pytest run takes the next index, so concurrent runs and tests do not meet)."""
    return 1 + (os.getpid() * 7 + index) % 200


def default_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment, else :func:`domain_id_for` (isolates runs)."""
    given = os.environ.get('ROS_DOMAIN_ID')
    return int(given) if given else domain_id_for()


def wait_for(predicate: Callable[[], Any], timeout_s: float = 5.0,
             poll_s: float = 0.01) -> Any:
    """Wait until ``predicate()`` is truthy; returns its value, or None on timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            return None
        time.sleep(poll_s)


def ros_env(install: Path | None, domain_id: int,
            extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for child nodes: the install tree (None: the source checkout) on the path,
    this domain, localhost discovery."""
    env = dict(os.environ)
    if install is None:
        env['PYTHONPATH'] = os.pathsep.join(
            p for p in (str(SOURCE_ROOT), env.get('PYTHONPATH', '')) if p)
    else:
        env['PYTHONPATH'] = os.pathsep.join(
            p for p in (str(site_packages(install)), env.get('PYTHONPATH', '')) if p)
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(
            p for p in (str(install / PACKAGE), env.get('AMENT_PREFIX_PATH', '')) if p)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra or {})
    return env


class NodeProcess:
    """One child process with its output in a log file; stopped with SIGINT, then harder.

    ``stdin=True`` gives it a pipe for control lines (:meth:`send`).
    """

    def __init__(self, command: Sequence[str], env: Mapping[str, str], log_path: Path,
                 stdin: bool = False) -> None:
        self.command = list(command)
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log: IO[bytes] = open(log_path, 'wb')
        self.popen = subprocess.Popen(
            self.command, env=dict(env), stdout=self._log, stderr=subprocess.STDOUT,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, start_new_session=True)

    @property
    def running(self) -> bool:
        """True until the process exits."""
        return self.popen.poll() is None

    def send(self, line: str) -> None:
        """Write a control line to the child's stdin (started with ``stdin=True``)."""
        if self.popen.stdin is None:
            raise RuntimeError(f'{self.command[0]} was started without a stdin pipe')
        self.popen.stdin.write((line + '\n').encode())
        self.popen.stdin.flush()

    def stop(self, first: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Signal ``first`` (SIGINT: the node's clean shutdown), then SIGTERM, then SIGKILL;
        returns the exit code."""
        for sig, wait in ((first, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self.popen.send_signal(sig)
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        code = self.popen.wait()
        if self.popen.stdin is not None:
            self.popen.stdin.close()
        if not self._log.closed:
            self._log.close()
        return code

    def output(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def emit_report(report: dict, json_path: str | None) -> None:
    """A tool's report as one JSON line on stdout (and in ``json_path`` when given)."""
    import json
    line = json.dumps(report)
    if json_path:
        Path(json_path).write_text(line + '\n')
    print(line)
