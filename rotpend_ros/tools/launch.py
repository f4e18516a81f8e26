"""Start the installed executables as processes, the way `ros2 run` does (no ros2 launch here).

Used by `make demo` and the process-level tests.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO, Mapping, Sequence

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


def default_domain_id() -> int:
    """ROS_DOMAIN_ID from the environment, else one derived from the pid (isolates runs)."""
    given = os.environ.get('ROS_DOMAIN_ID')
    return int(given) if given else 1 + os.getpid() % 200


def ros_env(install: Path | None, domain_id: int,
            extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for child nodes: the install tree on the path, localhost discovery."""
    env = dict(os.environ)
    if install is not None:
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
    """One child process with its output in a log file; stopped with SIGINT, then harder."""

    def __init__(self, command: Sequence[str], env: Mapping[str, str], log_path: Path) -> None:
        self.command = list(command)
        self.log_path = log_path
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log: IO[bytes] = open(log_path, 'wb')
        self.popen = subprocess.Popen(self.command, env=dict(env), stdout=self._log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True)

    @property
    def running(self) -> bool:
        """True until the process exits."""
        return self.popen.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (the node's clean shutdown), then SIGTERM, then SIGKILL; returns the code."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0),
                          (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            self.popen.send_signal(sig)
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        code = self.popen.wait()
        self._log.close()
        return code

    def output(self) -> str:
        """Everything the process printed so far."""
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
