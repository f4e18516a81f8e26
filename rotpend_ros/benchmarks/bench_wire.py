"""Wire protocol benchmark: decoder throughput and link round trips over pty pairs.

Prints one line per figure and, last, one JSON line with all of them. Figures depend on the
machine; nothing here is asserted.
"""
from __future__ import annotations

import argparse
import json
import random
import sys
import time
from typing import Callable

from rotpend_ros.core.link.ptybridge import PtyBridge
from rotpend_ros.core.link.transport import (CanTransport, SerialTransport, Transport,
                                             TransportError)
from rotpend_ros.core.wire import (
    CanFrameDecoder, CanIds, encode_can, encode_serial, Feedback, SerialFrameDecoder, Status,
    WireConfig)
from rotpend_ros.tools.wire_echo import echo_process, link_args, ping, summary


def random_feedback(rng: random.Random, wire: WireConfig, seq: int) -> Feedback:
    counts = tuple(rng.getrandbits(wire.counter_bits) for _ in range(wire.n_channels))
    return Feedback(seq % 65536, counts, Status(rng.randrange(16)),
                    rng.randrange(-2000, 2000), rng.getrandbits(32))


def _best_rate(count: int, run: Callable[[], int], repeats: int = 3) -> tuple[float, int]:
    """Best of ``repeats`` rates of ``run`` (items/s; the machine is shared) and its result."""
    best, decoded = 0.0, 0
    for _ in range(repeats):
        start = time.perf_counter()
        decoded = run()
        best = max(best, count / (time.perf_counter() - start))
    return best, decoded


def bench_serial_decoder(wire: WireConfig, count: int, garbage: bool) -> dict[str, float]:
    """Frames/s of the serial stream decoder fed 4 KiB reads, optionally between garbage."""
    rng = random.Random(1)
    parts = []
    for seq in range(count):
        if garbage:
            parts.append(rng.randbytes(rng.randrange(0, 16)))
        parts.append(encode_serial(random_feedback(rng, wire, seq), wire))
    stream = b''.join(parts)

    def run() -> int:
        decoder = SerialFrameDecoder(wire)
        return sum(len(decoder.feed(stream[i:i + 4096])) for i in range(0, len(stream), 4096))

    rate, decoded = _best_rate(count, run)
    return {'frames_per_s': round(rate), 'decoded': decoded, 'bytes': len(stream)}


def bench_can_decoder(wire: WireConfig, count: int) -> dict[str, float]:
    """Frames/s and samples/s of the CAN frame decoder."""
    rng = random.Random(2)
    frames = [f for seq in range(count)
              for f in encode_can(random_feedback(rng, wire, seq), CanIds(), wire)]

    def run() -> int:
        decoder = CanFrameDecoder(CanIds(), wire)
        return sum(decoder.decode(f) is not None for f in frames)

    rate, decoded = _best_rate(len(frames), run)
    return {'frames_per_s': round(rate), 'samples_per_s': round(rate * decoded / len(frames)),
            'decoded': decoded}


def bench_round_trip(kind: str, count: int) -> dict[str, float | int | str | None]:
    """Command-to-Feedback round trip to an echo device in another process over a pty bridge."""
    with PtyBridge() as bridge:
        host: Transport
        if kind == 'serial':
            host = SerialTransport(bridge.paths[0])
        else:
            host = CanTransport('slcan', bridge.paths[0], 500000, sleep_after_open=0)
        with host, echo_process(link_args(kind, bridge.paths[1]), count):
            return summary(f'{kind} over pty', ping(host, count, 2.0))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=100_000)
    parser.add_argument('--pings', type=int, default=2000)
    args = parser.parse_args(argv)
    results: dict[str, object] = {}
    for wire in (WireConfig(2, 16), WireConfig(3, 32)):
        tag = f'{wire.n_channels}ch{wire.counter_bits}'
        for garbage in (False, True):
            key = f'serial_decode_{tag}' + ('_garbage' if garbage else '')
            results[key] = r = bench_serial_decoder(wire, args.frames, garbage)
            print(f'{key}: {r["frames_per_s"]:,} frames/s ({r["decoded"]} of {args.frames})')
        results[f'can_decode_{tag}'] = r = bench_can_decoder(wire, args.frames)
        print(f'can_decode_{tag}: {r["frames_per_s"]:,} frames/s, {r["samples_per_s"]:,} '
              f'samples/s ({r["decoded"]} of {args.frames})')
    for kind in ('serial', 'slcan'):
        try:
            results[f'rtt_{kind}'] = r = bench_round_trip(kind, args.pings)
        except TransportError as err:  # the link failed mid-run (a host stall filled the pty)
            results[f'rtt_{kind}'] = {'error': str(err)}
            print(f'rtt_{kind}: not measured: {err}')
            continue
        print(f'rtt_{kind} (other process, pty bridge): p50 {r["p50_ms"]} ms, p99 '
              f'{r["p99_ms"]} ms, max {r["max_ms"]} ms, lost {r["lost"]} of {r["count"]}')
    print(json.dumps(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
