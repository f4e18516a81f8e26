"""Logging gates shared by the nodes: throttled warnings that cost one clock read.

/rosout conventions of the three nodes: INFO once at start-up (rig, rate, executor, transport
where there is one, how long the start took: :func:`rotpend_ros.ros.runtime.run` logs the
node's ``describe()``), on every controller mode change, on enable / disable / reset /
clear_fault / calibrate, on lifecycle transitions and at shutdown. WARN and ERROR are what a
user must act on: a refused or clamped command (throttled, one :class:`Throttle` per kind), a
second commander (once per publisher), a refused enable or parameter change, the share of
late samples crossing core.stats.LATE_WARN_FRACTION (5 %: timing is a figure in the
diagnostics, not a line per late sample); ERROR on a fault or a failed configure, with its
reason. Nothing per sample at INFO; nothing printed outside the logger.
"""
from __future__ import annotations

import math
import time

from rclpy.node import Node

#: a repeated warning (refused or clamped command) at most this often, s
WARN_THROTTLE_S = 2.0


class Throttle:
    """Throttled logging: True at most once per ``period_s``; one gate per kind of warning.

    Hand-written instead of rclpy's ``throttle_duration_sec`` filter, which inspects the
    caller's frame on every call, logged or not: 0.28 ms per suppressed call measured here, a
    seventh of a 2 ms sample period, paid on every late sample of an already overloaded loop.
    A gate costs one clock read; the logger is called only for the lines that are logged.
    """

    def __init__(self, period_s: float = WARN_THROTTLE_S) -> None:
        self.period_s = period_s
        self._next = -math.inf

    def __call__(self) -> bool:
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + self.period_s
        return True


class CommandWarnings:
    """The throttled WARN of a receiver whose command was altered: NaN/inf refused (0 V) or
    clamped to the voltage limit; one gate per kind, shared by simulator and driver."""

    def __init__(self) -> None:
        self.refused, self.clamped = Throttle(), Throttle()

    def report(self, node: Node, source: str, received: float | None, volts: float,
               applied: float, rejected: int, clamped: int, zero: str) -> None:
        """Warn if ``applied`` differs from ``volts`` (after the command went out: a logged
        line costs ~0.3 ms); ``zero`` says what the refusal did, the counts are the totals."""
        if applied == volts:
            return
        if not math.isfinite(volts):
            if self.refused():
                node.get_logger().warning(f'{source} {received!r} refused: {zero} '
                                          f'({rejected} refused so far)')
        elif self.clamped():
            node.get_logger().warning(f'{source} {volts:g} V clamped to {applied:g} V '
                                      f'({clamped} clamped so far)')


#: a sample counts as late when it comes this many sample periods after the previous one
LATE_PERIODS = 1.5


def log_crossing(node: Node, crossing: str, text: str) -> None:
    """A threshold crossing (core.stats.LateShare): WARN when it rose, INFO when it fell.
    Two call sites: rclpy refuses one call site logging at two severities."""
    if crossing == 'rose':
        node.get_logger().warning(text)
    else:
        node.get_logger().info(text)
