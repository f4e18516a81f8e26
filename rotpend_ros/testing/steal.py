"""Emulated hypervisor steal: ``python -m rotpend_ros.testing.steal [--share F] [--burst-ms MS]
[--max-ms MS] [--duration S | -- COMMAND ...]`` (root: SCHED_FIFO).

These 2-vCPU machines are shared: in CI the hypervisor took 15-45 % of the CPU for minutes
(the ``steal`` column of /proc/stat), in stalls that stopped a process for up to ~300 ms.
Steal cannot be asked of a hypervisor, so this tool stands in for it: per CPU a process pinned
to it at SCHED_FIFO 99 (above every thread of the rig, real-time ones included) busy-loops for
bursts of exponential length (mean ``--burst-ms``, at most ``--max-ms``) and sleeps between them
so that it takes ``--share`` of that CPU. With ``-- COMMAND`` it runs the command under that load
and exits with its code (e.g. the hardware-path tests: ``-- .venv/bin/python -m pytest -m
hil``); otherwise it runs for ``--duration`` s. Either way the last stdout line is JSON: the
share each CPU's burner took (its busy time over the wall time) and its longest burst.

Linux throttles real-time tasks to ``kernel.sched_rt_runtime_us`` (95 % by default), so even
``--share 1`` leaves the machine answering.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from typing import Any

STEAL_PRIORITY = 99  # above the rig's SCHED_FIFO 30-40 threads (tools/hil.py, tools/stress.py)


def burn(cpu: int, share: float, burst_s: float, max_s: float, seed: int,
         report: Any) -> None:
    """On ``cpu`` at SCHED_FIFO 99 until SIGTERM: busy bursts, then sleeps of the length that
    makes the busy fraction ``share``; writes 'busy_s wall_s longest_s' to ``report``."""
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(STEAL_PRIORITY))
    rnd = random.Random(seed * 1000 + cpu)
    busy = longest = 0.0
    start = time.monotonic()
    stop = False

    def on_term(*_: object) -> None:
        nonlocal stop
        stop = True
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while not stop:
        burst = min(rnd.expovariate(1.0 / burst_s), max_s)
        began = time.monotonic()
        end = began + burst
        while time.monotonic() < end:  # the stall: nothing else runs on this CPU
            pass
        took = time.monotonic() - began
        busy, longest = busy + took, max(longest, took)
        time.sleep(burst * (1.0 - share) / share)
    report.write(f'{busy} {time.monotonic() - start} {longest}\n')
    report.flush()


def start_burners(share: float, burst_s: float, max_s: float, seed: int
                  ) -> list[tuple[int, int, Any]]:
    """One forked burner per CPU this process may run on; (cpu, pid, the read end of its
    report pipe) each."""
    burners = []
    for cpu in sorted(os.sched_getaffinity(0)):
        read_fd, write_fd = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child burns until SIGTERM, reports, and leaves without cleanup
            os.close(read_fd)
            try:
                with os.fdopen(write_fd, 'w') as report:
                    burn(cpu, share, burst_s, max_s, seed, report)
            finally:
                os._exit(0)
        os.close(write_fd)
        burners.append((cpu, pid, os.fdopen(read_fd)))
    return burners


def stop_burners(burners: list[tuple[int, int, Any]]) -> dict[str, Any]:
    """SIGTERM each burner, wait for it, and collect its figures."""
    per_cpu = {}
    for cpu, pid, report in burners:
        os.kill(pid, signal.SIGTERM)
        os.waitpid(pid, 0)
        fields = report.read().split()
        report.close()
        if len(fields) == 3:
            busy, wall, longest = map(float, fields)
            per_cpu[str(cpu)] = {'share': round(busy / wall, 3) if wall else 0.0,
                                 'longest_burst_ms': round(longest * 1e3, 1)}
    return per_cpu


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[argv.index('--') + 1:] if '--' in argv else []
    own = argv[:argv.index('--')] if '--' in argv else argv
    parser = argparse.ArgumentParser(prog='steal', description=__doc__.split('\n')[0])
    parser.add_argument('--share', type=float, default=0.3, help='of each CPU, 0-1')
    parser.add_argument('--burst-ms', type=float, default=8.0, help='mean stall length')
    parser.add_argument('--max-ms', type=float, default=120.0, help='longest stall')
    parser.add_argument('--duration', type=float, default=60.0, help='s, without a command')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(own)
    if not 0.0 < args.share <= 1.0 or args.burst_ms <= 0 or args.max_ms <= 0:
        parser.error('--share must be in (0, 1], --burst-ms and --max-ms above 0')
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(STEAL_PRIORITY))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except PermissionError:
        print('steal: SCHED_FIFO refused (run as root)', file=sys.stderr)
        return 2
    burners = start_burners(args.share, args.burst_ms / 1e3, args.max_ms / 1e3, args.seed)
    code = 0
    began = time.monotonic()
    try:
        if command:
            code = subprocess.call(command)
        else:
            time.sleep(args.duration)
    except KeyboardInterrupt:
        code = 130
    finally:
        per_cpu = stop_burners(burners)
    print(json.dumps({'share': args.share, 'burst_ms': args.burst_ms, 'max_ms': args.max_ms,
                      'wall_s': round(time.monotonic() - began, 1), 'cpus': per_cpu,
                      'command': command, 'exit_code': code}))
    return code


if __name__ == '__main__':
    sys.exit(main())
