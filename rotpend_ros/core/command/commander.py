"""One commander: a receiver of commands follows one publisher at a time.

Anyone on a DDS domain can publish motor_command; two controllers (a second ``ros2 run``, a
forgotten script) would otherwise both drive the motor, each undoing the other. The receiver
(driver_node, simulator_node) identifies each message's publisher by its GID and asks
:class:`CommanderGate` whether to follow it: the first publisher after ``hand_over`` (the
driver's enable, the simulator's reset) becomes the commander; any other is refused and
counted. A commander that falls silent for ``hold_s`` gives way to the next publisher (a
restarted controller is a new publisher; while armed the driver's watchdog trips long before).
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class CommanderGate:
    """Which publisher's commands a receiver follows.

    Parameters
    ----------
    hold_s : float
        A commander silent this long (s) gives way to the next publisher.
    """

    hold_s: float
    commander: bytes | None = None
    last_t: float = float('-inf')
    refused: dict[bytes, int] = field(default_factory=dict)
    handovers: int = 0

    def hand_over(self) -> None:
        """The next publisher to send becomes the commander (enable, reset)."""
        self.commander = None

    def admit(self, gid: bytes, now: float) -> tuple[bool, bool]:
        """A command from publisher ``gid`` at ``now`` (s).

        Returns
        -------
        (follow, first_refusal) : tuple of bool
            ``follow``: the command is the commander's (apply it); ``first_refusal``: the
            first refused command of this publisher (the receiver warns once per publisher).
        """
        if (self.commander is None or gid == self.commander
                or now - self.last_t > self.hold_s):
            if gid != self.commander:
                self.handovers += 1
                self.commander = gid
            self.last_t = now
            return True, False
        count = self.refused.get(gid, 0) + 1
        self.refused[gid] = count
        return False, count == 1

    @property
    def refused_total(self) -> int:
        """Commands refused from publishers other than the commander, in all."""
        return sum(self.refused.values())

    def recent(self, now: float, within_s: float) -> bool:
        """Whether the commander sent within ``within_s`` (s) of ``now``."""
        return self.commander is not None and now - self.last_t <= within_s
