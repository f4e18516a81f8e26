"""The live view's parameters (section ``live``) and its bookkeeping, without ROS.

nodes/live_node.py serves a rig's contract topics, its URDF and the joint transforms over the
Foxglove WebSocket protocol; what it counts (samples lost before they reached it, transforms
it skipped by its rate limit) is computed here.
"""
from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field

from rotpend_ros.core.schema import ConfigError, spec

#: a sample counts as lost when the next stamp comes this many periods later or more
GAP_PERIODS = 1.5


@dataclass(frozen=True)
class LiveParams:
    """The Foxglove WebSocket server of the live view (section ``live``; live_node)."""

    host: str = field(default='127.0.0.1', metadata=spec(
        'address the Foxglove WebSocket server listens on (loopback by default; 0.0.0.0 for '
        'every interface)'))
    port: int = field(default=8765, metadata=spec(
        'TCP port of the Foxglove WebSocket server (0: a free port, named in the start-up '
        'line)', '', 0, 65535))
    transform_rate_hz: float = field(default=60.0, metadata=spec(
        'most joint transforms (/tf) per second sent to a viewer; samples between are '
        'skipped and counted (0: every sample)', 'Hz', 0.0, 10000.0))
    client_backlog: int = field(default=1024, metadata=spec(
        'messages queued per viewer before the oldest is dropped (bounds the memory a viewer '
        'that never reads can hold)', 'messages', 16, 100000))

    def __post_init__(self) -> None:
        try:
            ipaddress.ip_address(self.host)
        except ValueError:
            raise ConfigError(f"parameter 'live.host': {self.host!r} is not an IP address "
                              "(e.g. '127.0.0.1', '0.0.0.0', '::1')") from None


class SampleGaps:
    """Samples lost on the way to a subscriber, told from the gaps between their stamps.

    Parameters
    ----------
    period_s : float
        The rig's sample period, s.
    """

    def __init__(self, period_s: float) -> None:
        self.period_ns = period_s * 1e9
        self.last_ns: int | None = None
        self.received = 0
        self.lost = 0
        self.repeated = 0

    def observe(self, stamp_ns: int) -> int:
        """Count a sample stamped ``stamp_ns`` (ns); returns how many were lost before it.

        A stamp equal to the last (a re-sent sample) counts as repeated; a stamp earlier than
        the last (a simulator reset, a restarted rig) starts the count again.
        """
        last, self.last_ns = self.last_ns, stamp_ns
        if last is not None and stamp_ns == last:
            self.repeated += 1
            return 0
        self.received += 1
        if last is None or stamp_ns < last:
            return 0
        gap = stamp_ns - last
        if gap < GAP_PERIODS * self.period_ns:
            return 0
        lost = int(round(gap / self.period_ns)) - 1
        self.lost += lost
        return lost


class RateGate:
    """True at most ``rate_hz`` times per second of the stamps given (0: always).

    Parameters
    ----------
    rate_hz : float
        Largest rate of passed stamps, 1/s; 0 passes every one.
    """

    def __init__(self, rate_hz: float) -> None:
        self.min_gap_ns = 0 if rate_hz <= 0.0 else int(1e9 / rate_hz)
        self.next_ns: int | None = None
        self.passed = 0
        self.skipped = 0

    def __call__(self, stamp_ns: int) -> bool:
        """Whether the sample stamped ``stamp_ns`` (ns) goes out; a skipped one is counted.

        The passed stamps keep to a schedule of one per ``1 / rate_hz`` (so 500 Hz samples
        give 60 per second at 60 Hz, not one per 18 ms); a stamp before the schedule's
        window (a reset) starts it again.
        """
        gap, due = self.min_gap_ns, self.next_ns
        if gap and due is not None and due - gap <= stamp_ns < due:
            self.skipped += 1
            return False
        on_schedule = gap and due is not None and due <= stamp_ns < due + gap
        self.next_ns = due + gap if on_schedule else stamp_ns + gap
        self.passed += 1
        return True
