"""What the emulated device received, as the tests measure the wire: every Command and
Heartbeat with its host monotonic arrival time, and the device's events, as text lines another
process can read (:class:`WireLog`), and read back (:func:`read_wire_log`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import IO, Iterable

from rotpend_ros.core.wire import Command, Heartbeat


@dataclass
class CommandRecord:
    """A Command as the device received it, with its host monotonic arrival time (s)."""

    t: float
    seq: int
    enable: bool
    setpoint: int


class WireLog:
    """Received Commands, Heartbeats and device events, as text lines (``C t seq enable
    setpoint``, ``H t seq``, ``E t name detail``), written as they happen so another process
    can read them."""

    def __init__(self, stream: IO[str] | None, keep: bool | None = None) -> None:
        self.stream = stream
        # Kept in memory for in-process readers; a process that writes a file (the
        # device_emulator) keeps nothing, or a soak would see its memory grow 3 MB a minute.
        self.keep = stream is None if keep is None else keep
        self.n_commands = 0
        self.commands: list[CommandRecord] = []
        self.heartbeats: list[float] = []
        self.events: list[tuple[float, str, str]] = []

    def command(self, t: float, msg: Command) -> None:
        self.n_commands += 1
        if self.keep:
            self.commands.append(CommandRecord(t, msg.seq, msg.enable, msg.setpoint))
        if self.stream is not None:
            self.stream.write(f'C {t:.6f} {msg.seq} {int(msg.enable)} {msg.setpoint}\n')

    def heartbeat(self, t: float, msg: Heartbeat) -> None:
        if self.keep:
            self.heartbeats.append(t)
        if self.stream is not None:
            self.stream.write(f'H {t:.6f} {msg.seq}\n')

    def event(self, t: float, name: str, detail: str = '') -> None:
        self.events.append((t, name, detail))
        if self.stream is not None:
            self.stream.write(f'E {t:.6f} {name} {detail}\n')
            self.stream.flush()

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()


def parse_wire_lines(lines: Iterable[str]) -> tuple[list[CommandRecord],
                                                    list[tuple[float, str, str]]]:
    """Commands and events of lines written by :class:`WireLog` (other lines skipped)."""
    commands, events = [], []
    for line in lines:
        parts = line.split()
        if len(parts) >= 5 and parts[0] == 'C':
            commands.append(CommandRecord(float(parts[1]), int(parts[2]), parts[3] == '1',
                                          int(parts[4])))
        elif len(parts) >= 3 and parts[0] == 'E':
            events.append((float(parts[1]), parts[2], ' '.join(parts[3:])))
    return commands, events


def read_wire_log(path: str) -> tuple[list[CommandRecord], list[tuple[float, str, str]]]:
    """Commands and events of a log written by :class:`WireLog`."""
    with open(path, encoding='utf-8') as stream:
        return parse_wire_lines(stream)
