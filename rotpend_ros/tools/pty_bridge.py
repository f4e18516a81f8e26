"""pty_bridge: a PtyBridge null-modem in a process of its own, steered by stdin lines.

Prints ``{"a": PATH, "b": PATH}`` once the devices exist, then obeys ``disconnect SIDE``,
``reconnect SIDE`` and ``quit`` lines, answering each with ``ok LINE``.  Its own process keeps
the forwarding thread away from the GIL of a busy test or demo process.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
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
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rt-priority', type=int, default=0)
    args = parser.parse_args(argv)
    if args.rt_priority > 0:
        problem = set_realtime(args.rt_priority)  # the forwarding thread inherits it
        if problem:
            print(f'pty_bridge: warning: {problem}', file=sys.stderr)
    with PtyBridge() as bridge:
        print(json.dumps({'a': bridge.paths[0], 'b': bridge.paths[1]}), flush=True)
        serve(bridge, sys.stdin, sys.stdout)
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
