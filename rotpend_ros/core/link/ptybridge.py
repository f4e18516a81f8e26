"""A virtual null-modem cable between two serial devices, built from two pty pairs.

Each side is a pty pair; a background thread copies bytes from one master end to the other, so
whatever a program writes to side A's device (the pty slave) can be read from side B's device
and back, as through a cable between two USB serial adapters. Programs open the stable symlinks
in :attr:`PtyBridge.paths`; they survive :meth:`PtyBridge.disconnect` and
:meth:`PtyBridge.reconnect`, which unplug and replug one side (the new pty gets a new
/dev/pts number, as a re-enumerated USB device would).

python-can's ``slcan`` interface works with one bus at each end: each bus sends its setup lines
(``C``, ``S6``, an empty line, ``O``, each ending in CR) to its peer, and the slcan reader
ignores every line that does not start with a frame letter (t, T, r, R, d, D, b, B, x). It
never waits for the OK (CR) or error (BEL) reply of a real adapter, so a device-side
program must either answer such lines with CR or ignore them, and must send each frame as one
well-formed line such as ``t1018...\\r``.
"""
from __future__ import annotations

import contextlib
import errno
import os
import select
import shutil
import tempfile
import threading
import tty
from types import TracebackType


class _Side:
    """One pty pair: the master the bridge forwards through, and a slave the bridge holds open
    so that the master never reads EIO while no program has the device open."""

    def __init__(self, link: str) -> None:
        self.master, self.slave = os.openpty()
        try:
            tty.setraw(self.slave)  # no echo or line editing before a program sets the port up
            os.set_blocking(self.master, False)
            self.device = os.ttyname(self.slave)
            tmp = link + '.new'
            os.symlink(self.device, tmp)
            os.replace(tmp, link)  # atomic: a program never sees the link missing or half made
        except OSError:
            self.close()
            raise
        self.pending = bytearray()  # bytes for this side's reader not yet written to its master

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


class PtyBridge:
    """Two pty pairs whose master ends are cross-connected by a thread; a context manager.

    Parameters
    ----------
    link_dir : str or None
        Directory for the device symlinks ``a`` and ``b``; a private temporary one if None
        (removed on close).
    buffer_limit : int
        Bytes held per direction when a reader falls behind (or has not opened its end yet);
        beyond it the oldest bytes are dropped and counted in :attr:`bytes_dropped`, as on a
        cable without flow control, so a reader that opens its end late (its open flushes the
        pty) gets the most recent bytes, contiguous with what follows: never a burst of
        frames seconds older than the next (which a driver's continuity check would take for
        a lost device, unwrap_lost).
    """

    def __init__(self, link_dir: str | None = None, buffer_limit: int = 65536) -> None:
        self._own_dir = link_dir is None
        self._dir = tempfile.mkdtemp(prefix='ptybridge-') if link_dir is None else link_dir
        self.paths = (os.path.join(self._dir, 'a'), os.path.join(self._dir, 'b'))
        self.buffer_limit = buffer_limit
        self.bytes_forwarded = [0, 0]  # per destination side
        self.bytes_dropped = 0
        self._lock = threading.Lock()
        self._sides: list[_Side | None] = [None, None]
        self._paused = False
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = os.pipe()
        try:
            self._sides = [_Side(self.paths[0]), _Side(self.paths[1])]
        except OSError:
            self.close()
            raise

    def __enter__(self) -> PtyBridge:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> PtyBridge:
        """Start forwarding; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='ptybridge', daemon=True)
            self._thread.start()
        return self

    def device(self, side: int) -> str | None:
        """Current /dev/pts path of a side (0 or 1), None while it is disconnected."""
        with self._lock:
            current = self._sides[side]
            return None if current is None else current.device

    def backlog(self, side: int) -> int:
        """Bytes held for a side's reader, not yet written into its pty."""
        with self._lock:
            current = self._sides[side]
            return 0 if current is None else len(current.pending)

    def disconnect(self, side: int) -> None:
        """Unplug a side: its pty is closed (a program reading it gets end of file, writing it
        gets EIO) and its symlink removed; bytes sent towards it are dropped."""
        with self._lock:
            current = self._sides[side]
            if current is not None:
                self._sides[side] = None
                current.close()
                with contextlib.suppress(FileNotFoundError):  # removed by someone else
                    os.unlink(self.paths[side])
        self._wake()

    def reconnect(self, side: int) -> None:
        """Plug a side back in as a new pty behind the same symlink."""
        with self._lock:
            if self._sides[side] is None:
                self._sides[side] = _Side(self.paths[side])
        self._wake()

    def pause(self) -> None:
        """Stop forwarding, both ways, while the devices stay open: bytes are dropped."""
        with self._lock:
            self._paused = True

    def resume(self) -> None:
        """Forward again after :meth:`pause`."""
        with self._lock:
            self._paused = False
        self._wake()

    def inject(self, side: int, data: bytes) -> None:
        """Deliver ``data`` to the program on ``side`` as if its peer had sent it."""
        with self._lock:
            self._queue(side, bytes(data))
        self._wake()

    def close(self) -> None:
        """Stop the thread and close every file descriptor; idempotent."""
        with self._lock:
            self._stopping = True
        if self._wake_w >= 0:
            self._wake()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        for i, current in enumerate(self._sides):
            if current is not None:
                current.close()
                self._sides[i] = None
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                os.close(fd)
        self._wake_r = self._wake_w = -1
        if self._own_dir:
            shutil.rmtree(self._dir, ignore_errors=True)
        else:
            for path in self.paths:
                if os.path.lexists(path):
                    os.unlink(path)

    def _wake(self) -> None:
        os.write(self._wake_w, b'x')

    def _run(self) -> None:
        while True:
            with self._lock:
                if self._stopping:
                    return
                sides = [s for s in self._sides if s is not None]
                readers = [s.master for s in sides] + [self._wake_r]
                writers = [s.master for s in sides if s.pending]
            try:
                readable, writable, _ = select.select(readers, writers, [])
            except OSError as exc:  # a side was closed under us: take the new set of fds
                if exc.errno == errno.EBADF:
                    continue
                raise
            with self._lock:
                if self._wake_r in readable:
                    os.read(self._wake_r, 4096)
                for index, current in enumerate(self._sides):
                    if current is not None and current.master in readable:
                        self._forward(current, 1 - index)
                    if current is not None and current.master in writable:
                        self._flush(current)

    def _forward(self, source: _Side, dest: int) -> None:
        try:
            data = os.read(source.master, 65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EIO: the slave end is being reopened; nothing to read
            if exc.errno == errno.EIO:
                return
            raise
        if self._paused or self._sides[dest] is None:
            self.bytes_dropped += len(data)
            return
        self._queue(dest, data)

    def _queue(self, dest: int, data: bytes) -> None:
        target = self._sides[dest]
        if target is None:
            self.bytes_dropped += len(data)
            return
        target.pending += data
        excess = len(target.pending) - self.buffer_limit
        if excess > 0:
            del target.pending[:excess]  # the oldest: see buffer_limit
            self.bytes_dropped += excess
        self._flush(target)

    def _flush(self, target: _Side) -> None:
        try:
            written = os.write(target.master, target.pending)
        except (BlockingIOError, InterruptedError):
            return
        del target.pending[:written]
        index = self._sides.index(target)
        self.bytes_forwarded[index] += written
