"""Why the driver forces zero output, and what it counts: the latched faults, those a stall of
the host alone can latch, and the driver's monotonic counters (each fault with its own)."""
from __future__ import annotations

import enum
from dataclasses import dataclass


class Fault(str, enum.Enum):
    """Why the driver forced zero output (latched until clear_fault)."""

    COMMAND_WATCHDOG = 'command_watchdog'
    STALE_ENCODER = 'stale_encoder'
    ARM_LIMIT = 'arm_limit'
    DEVICE_FAULT = 'device_fault'
    DEVICE_WATCHDOG = 'device_watchdog'
    LINK_LOST = 'link_lost'
    UNWRAP_LOST = 'unwrap_lost'
    DEVICE_RESET = 'device_reset'
    ARM_STALL = 'arm_stall'


#: The faults a stall of the host alone can latch (a late I/O thread or controller, a device
#: that heard nothing for its watchdog's time): what a test or a two-host run may clear and
#: arm again after, where the stall is not its subject.
TIMING_FAULTS = (Fault.STALE_ENCODER.value, Fault.COMMAND_WATCHDOG.value,
                 Fault.DEVICE_WATCHDOG.value)


@dataclass
class DriverCounters:
    """Monotonic counters of the driver, all in diagnostics."""

    feedback_received: int = 0
    feedback_stale_seq: int = 0
    commands_received: int = 0
    commands_rejected: int = 0
    commands_clamped: int = 0
    commands_sent: int = 0
    faults: int = 0
    watchdog_faults: int = 0
    stale_faults: int = 0
    arm_limit_faults: int = 0
    device_faults: int = 0
    device_watchdog_faults: int = 0
    link_faults: int = 0
    unwrap_faults: int = 0
    device_reset_faults: int = 0
    stall_faults: int = 0
    lost_disables: int = 0
    disable_resends: int = 0
    calibrations: int = 0
    samples_uncalibrated: int = 0
    enables: int = 0
    enables_refused: int = 0
    clears: int = 0

    def as_dict(self) -> dict[str, int]:
        """Counters by name."""
        return dict(self.__dict__)


FAULT_COUNTER = {Fault.COMMAND_WATCHDOG: 'watchdog_faults', Fault.STALE_ENCODER: 'stale_faults',
                 Fault.ARM_LIMIT: 'arm_limit_faults', Fault.DEVICE_FAULT: 'device_faults',
                 Fault.DEVICE_WATCHDOG: 'device_watchdog_faults', Fault.LINK_LOST: 'link_faults',
                 Fault.UNWRAP_LOST: 'unwrap_faults', Fault.DEVICE_RESET: 'device_reset_faults',
                 Fault.ARM_STALL: 'stall_faults'}
