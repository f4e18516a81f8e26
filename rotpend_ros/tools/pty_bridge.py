"""pty_bridge: a virtual null-modem cable (two serial devices wired together) for a rig.

    ros2 run rotpend_ros pty_bridge --link-dir /tmp/rig       # /tmp/rig/a <-> /tmp/rig/b

Prints ``{"a": PATH, "b": PATH}`` once the devices exist (open ``a`` in driver_node, ``b`` in
device_emulator), then obeys ``disconnect SIDE``, ``reconnect SIDE`` and ``quit`` lines on stdin,
answering each with ``ok LINE``; end of input, Ctrl-C or SIGTERM end it too (``--until-signal``
ignores stdin, for a background job).  Its own process keeps the forwarding thread away from the
GIL of a busy test or demo process.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
from types import FrameType
from typing import IO

from rotpend_ros.core.host.driver_loop import set_realtime
from rotpend_ros.core.link.ptybridge import PtyBridge


def serve(bridge: PtyBridge, commands: IO[str], replies: IO[str]) -> None:
    """Obey control lines until ``quit`` or end of input."""
    for line in commands:
        words = line.split()
        if words[:1] == ['quit']:
            break
        if len(words) == 2 and words[0] in ('disconnect', 'reconnect') and words[1] in '01':
            getattr(bridge, words[0])(int(words[1]))
            print(f'ok {line.strip()}', file=replies, flush=True)
        else:
            print(f'error {line.strip()}', file=replies, flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='pty_bridge', description=__doc__.split('\n')[0])
    parser.add_argument('--link-dir', help='directory for the two device symlinks a and b '
                        '(created if missing; default: a private temporary directory)')
    parser.add_argument('--until-signal', action='store_true',
                        help='ignore stdin; run until Ctrl-C or SIGTERM')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of the forwarding thread (0: normal)')
    args = parser.parse_args(argv)
    if args.rt_priority > 0:
        problem = set_realtime(args.rt_priority)  # the forwarding thread inherits it
        if problem:
            print(f'pty_bridge: warning: {problem}', file=sys.stderr)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()
        if not args.until_signal:
            raise KeyboardInterrupt
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        if args.link_dir:
            os.makedirs(args.link_dir, exist_ok=True)
        with PtyBridge(args.link_dir) as bridge:
            print(json.dumps({'a': bridge.paths[0], 'b': bridge.paths[1]}), flush=True)
            if args.until_signal:
                stop.wait()
            else:
                serve(bridge, sys.stdin, sys.stdout)
    except KeyboardInterrupt:
        pass
    except OSError as err:
        print(f'pty_bridge: cannot create the devices: {err}', file=sys.stderr)
        return 1
    return 0


class BridgeProcess:
    """Client of a pty_bridge child: :attr:`paths`, :meth:`disconnect`, :meth:`reconnect`."""

    def __init__(self, env: dict[str, str], rt_priority: int = 0) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, '-m', 'rotpend_ros.tools.pty_bridge', '--rt-priority',
             str(rt_priority)], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)
        first = self.popen.stdout.readline()
        if not first:
            self.close()
            raise RuntimeError('pty_bridge did not start')
        paths = json.loads(first)
        self.paths = (paths['a'], paths['b'])

    def _ask(self, line: str) -> None:
        self.popen.stdin.write(line + '\n')
        self.popen.stdin.flush()
        answer = self.popen.stdout.readline().strip()
        if answer != f'ok {line}':
            raise RuntimeError(f'pty_bridge answered {answer!r} to {line!r}')

    def disconnect(self, side: int) -> None:
        """Unplug a side (its pty closes; the symlink goes)."""
        self._ask(f'disconnect {side}')

    def reconnect(self, side: int) -> None:
        """Plug a side back in as a new pty behind the same symlink."""
        self._ask(f'reconnect {side}')

    def close(self) -> None:
        """Stop the child; idempotent."""
        if self.popen.poll() is None:
            try:
                self.popen.stdin.write('quit\n')
                self.popen.stdin.flush()
            except BrokenPipeError:
                pass
            try:
                self.popen.wait(5.0)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        for stream in (self.popen.stdin, self.popen.stdout):
            if stream is not None and not stream.closed:
                stream.close()


if __name__ == '__main__':
    sys.exit(main())
