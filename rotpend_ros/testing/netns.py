"""Two network namespaces joined by a veth pair: two "hosts" on one machine.

Made with iproute2 (``ip netns`` / ``ip link``), which needs root (or CAP_NET_ADMIN and a
writable /run/netns). Traffic stays inside the pair: neither namespace has a route out. Each
side gets loopback up, a /30 address and a multicast route on its veth, so DDS discovery with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (multicast SPDP on 239.255.0.1) crosses the link.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from dataclasses import dataclass


def _ip(*args: str, netns: str | None = None) -> str:
    command = ['ip', *(['-n', netns] if netns else []), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=10)
    if done.returncode != 0:
        raise OSError(f"{' '.join(command)}: {done.stderr.strip() or done.returncode}")
    return done.stdout


def netns_problem() -> str:
    """Why two namespaces cannot be made here ('' if they can)."""
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    if os.geteuid() != 0:
        return 'creating network namespaces needs root (or CAP_NET_ADMIN)'
    probe = f'rpprobe{os.getpid()}'
    try:
        _ip('netns', 'add', probe)
    except OSError as exc:
        return str(exc)
    _ip('netns', 'del', probe)
    return ''


@dataclass
class Side:
    """One end: its namespace, veth and address."""

    netns: str
    veth: str
    address: str


class TwoHosts:
    """Namespaces ``rp<pid>a`` / ``rp<pid>b`` joined by a veth pair; a context manager that
    removes both (and so the pair) on exit.

    Parameters
    ----------
    tag : str
        Makes the names unique (default: this process's id).
    subnet : str
        First three octets of the /30 (x.1 on side a, x.2 on side b).
    """

    def __init__(self, tag: str | None = None, subnet: str = '10.213.77') -> None:
        tag = tag or str(os.getpid())
        self.a = Side(f'rp{tag}a', f'rp{tag}a', f'{subnet}.1')
        self.b = Side(f'rp{tag}b', f'rp{tag}b', f'{subnet}.2')
        self._made: list[str] = []

    def __enter__(self) -> TwoHosts:
        try:
            for side in (self.a, self.b):
                _ip('netns', 'add', side.netns)
                self._made.append(side.netns)
            _ip('link', 'add', self.a.veth, 'type', 'veth', 'peer', 'name', self.b.veth)
            for side in (self.a, self.b):
                _ip('link', 'set', side.veth, 'netns', side.netns)
                _ip('addr', 'add', f'{side.address}/30', 'dev', side.veth, netns=side.netns)
                _ip('link', 'set', 'lo', 'up', netns=side.netns)
                _ip('link', 'set', side.veth, 'up', netns=side.netns)
                _ip('route', 'add', '224.0.0.0/4', 'dev', side.veth, netns=side.netns)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Delete the namespaces made (the veth pair goes with them)."""
        while self._made:
            name = self._made.pop()
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True, timeout=10)


def link_counters(veth: str, netns: str | None = None) -> dict[str, int]:
    """Bytes and packets through a veth (``netns`` None: this process's namespace)."""
    stats = json.loads(_ip('-s', '-j', 'link', 'show', veth, netns=netns))[0]['stats64']
    return {'rx_bytes': stats['rx']['bytes'], 'tx_bytes': stats['tx']['bytes'],
            'rx_packets': stats['rx']['packets'], 'tx_packets': stats['tx']['packets']}


def link_outage(veth: str, seconds: float, netns: str | None = None) -> tuple[float, float]:
    """Take a veth down for ``seconds`` and up again (both ends lose carrier); returns the
    monotonic times it went down and came back, s."""
    _ip('link', 'set', veth, 'down', netns=netns)
    t_down = time.monotonic()
    time.sleep(seconds)  # the outage itself
    _ip('link', 'set', veth, 'up', netns=netns)
    return t_down, time.monotonic()
