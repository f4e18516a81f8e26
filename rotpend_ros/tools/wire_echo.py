"""Stand-in device and pinger for link tests and benchmarks, one process at each end of a link.

``wire_echo echo ...`` answers every Command (and Heartbeat) with a Feedback of the same seq;
``wire_echo ping ...`` measures round trips against it and prints one JSON line.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Iterator

from rotpend_ros.core.link.transport import (CanTransport, SerialTransport, Transport,
                                             TransportError)
from rotpend_ros.core.wire import Command, Feedback, Heartbeat, WireConfig
from rotpend_ros.ros.paths import SOURCE_ROOT

WARMUP_SEQ = 0x8000


def link_args(kind: str, device: str, bitrate: int = 500000) -> list[str]:
    """Command-line options naming a serial (``kind='serial'``) or slcan link on ``device``."""
    if kind == 'serial':
        return ['--serial', device]
    if kind == 'slcan':
        return ['--can-interface', 'slcan', '--can-bitrate', str(bitrate), '--can-option',
                'sleep_after_open=0', '--can-channel', device]
    raise ValueError(f'unknown link kind {kind!r}; use serial or slcan')


@contextlib.contextmanager
def echo_process(link: list[str], count: int,
                 timeout_s: float = 5.0) -> Iterator[subprocess.Popen[str]]:
    """Run an echo device in a child process for the ``with`` block; it is killed if still
    running at the end. Its stdout (one JSON line when it finishes) is a pipe."""
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        p for p in (str(SOURCE_ROOT), os.environ.get('PYTHONPATH')) if p)}
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rotpend_ros.tools.wire_echo', 'echo', '--count', str(count),
         '--timeout', str(timeout_s), *link], stdout=subprocess.PIPE, text=True, env=env)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()


def reply_to(msg: Command | Heartbeat, wire: WireConfig) -> Feedback:
    """The Feedback the echo device answers ``msg`` with: same seq, seq-derived counts."""
    counts = tuple((msg.seq + i) % (1 << wire.counter_bits) for i in range(wire.n_channels))
    return Feedback(msg.seq, counts, timestamp_us=time.monotonic_ns() // 1000 % (1 << 32))


def echo(transport: Transport, wire: WireConfig, count: int, idle_timeout_s: float) -> int:
    """Answer messages until ``count`` Commands were answered or the link is idle too long.

    Returns
    -------
    int
        Commands answered.
    """
    answered = 0
    while answered < count:
        msgs = transport.poll(idle_timeout_s)
        if not msgs:
            break
        for msg in msgs:
            if isinstance(msg, (Command, Heartbeat)):
                transport.send(reply_to(msg, wire))
                answered += isinstance(msg, Command)
    return answered


def _await_reply(transport: Transport, seq: int, deadline: float) -> bool:
    mask = (1 << transport.seq_bits) - 1
    while time.monotonic() < deadline:
        for msg in transport.poll(deadline - time.monotonic()):
            if isinstance(msg, Feedback) and msg.seq == seq & mask:
                return True
    return False


def warm_up(transport: Transport, timeout_s: float) -> None:
    """Heartbeat until the echo device answers, then let stale answers drain."""
    deadline = time.monotonic() + timeout_s
    seq = WARMUP_SEQ
    while not _await_reply(transport, seq, min(deadline, time.monotonic() + 0.1)):
        if time.monotonic() >= deadline:
            raise TransportError(f'no echo device answered within {timeout_s} s')
        seq += 1
        transport.send(Heartbeat(seq))
    while transport.poll(0.05):
        pass


def ping(transport: Transport, count: int, timeout_s: float) -> list[float | None]:
    """Round-trip times in s of ``count`` Commands; None for one not answered within timeout."""
    warm_up(transport, max(timeout_s, 5.0))
    times: list[float | None] = []
    for seq in range(count):
        start = time.perf_counter()
        transport.send(Command(seq, True, seq % 1000))
        answered = _await_reply(transport, seq, time.monotonic() + timeout_s)
        times.append(time.perf_counter() - start if answered else None)
    return times


def summary(name: str, times: list[float | None]) -> dict[str, float | int | str | None]:
    """Count, losses and latency statistics in ms of a ping run (None without replies)."""
    got = sorted(t * 1e3 for t in times if t is not None)
    result: dict[str, float | int | str | None] = {
        'link': name, 'count': len(times), 'lost': len(times) - len(got)}
    for key, q in (('p50_ms', 0.5), ('p99_ms', 0.99), ('max_ms', 1.0)):
        result[key] = round(got[min(len(got) - 1, int(q * len(got)))], 4) if got else None
    result['mean_ms'] = round(statistics.fmean(got), 4) if got else None
    return result


def _option(text: str) -> tuple[str, object]:
    key, _, value = text.partition('=')
    for convert in (int, float):
        try:
            return key, convert(value)
        except ValueError:
            continue
    return key, value


def open_from_args(args: argparse.Namespace, wire: WireConfig) -> Transport:
    """The transport named by the command line."""
    if args.serial:
        return SerialTransport(args.serial, args.baud, wire)
    options = dict(_option(o) for o in args.can_option)
    return CanTransport(args.can_interface, args.can_channel, args.can_bitrate, wire=wire,
                        **options)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('mode', choices=('echo', 'ping'))
    link = parser.add_mutually_exclusive_group(required=True)
    link.add_argument('--serial', help='serial device or pyserial URL')
    link.add_argument('--can-interface', help='python-can interface name')
    parser.add_argument('--baud', type=int, default=115200)
    parser.add_argument('--can-channel')
    parser.add_argument('--can-bitrate', type=int)
    parser.add_argument('--can-option', action='append', default=[], metavar='KEY=VALUE',
                        help='extra can.Bus argument, e.g. sleep_after_open=0')
    parser.add_argument('--channels', type=int, default=2)
    parser.add_argument('--counter-bits', type=int, default=16)
    parser.add_argument('--count', type=int, default=1000)
    parser.add_argument('--timeout', type=float, default=2.0, help='s; echo: idle timeout')
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    wire = WireConfig(args.channels, args.counter_bits)
    try:
        with open_from_args(args, wire) as transport:
            if args.mode == 'echo':
                answered = echo(transport, wire, args.count, args.timeout)
                print(json.dumps({'answered': answered, **transport.counters()}))
            else:
                name = args.serial or f'{args.can_interface}:{args.can_channel}'
                print(json.dumps(summary(name, ping(transport, args.count, args.timeout))))
    except TransportError as exc:
        print(f'wire_echo: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
