"""The controller's law inside the rig process (``driver.control: in_loop``).

:class:`InLoopLaw` wraps the controller controller_node runs (the parent builds it from the
same ``controller`` and ``swing_up`` sections with core/node_forms.node_controller: the float
law of core/compiled/control.py) and applies controller_node's rules to each device sample:

* samples the law did not see (a gap of the device clock of more than one period) are told
  to it first (``missed``), as controller_node does from the joint_states stamps;
* the driver leaving ``armed`` (a fault, a disable) while the law swings up or balances puts it
  in ``idle``; only its own :meth:`InLoopLaw.enable` starts a swing-up again (DESIGN.md);
* the law answers every sample, 0 V when idle, so the driver's command watchdog is fed by it
  as it is by controller_node's commands.

It imports nothing of the controllers itself: they arrive pickled, and their modules come
with them.
"""
from __future__ import annotations

import threading
from typing import Any, Sequence

import numpy as np

#: controller/mode values in the order a ring sample carries them (``mode`` field: index + 1,
#: 0 = no law in the loop); core/control/supervisor.Mode's values
MODES = ('idle', 'swing_up', 'balance', 'fault')


class InLoopLaw:
    """One controller run on each sample of the rig's I/O thread; thread-safe.

    Parameters
    ----------
    controller : SwitchingController
        The law (a FastSwitchingController as controller_node runs it), idle or enabled as
        built.
    dt : float
        Sample period, s.
    """

    def __init__(self, controller: Any, dt: float) -> None:
        self.controller = controller
        self.dt = dt
        self.lock = threading.Lock()
        self._driver_state = ''
        self._device_t: float | None = None
        self.counts = {'law_samples': 0, 'law_missed': 0, 'law_idled_by_driver': 0,
                       'law_retunes': 0}

    @property
    def mode(self) -> str:
        """The law's mode (one of :data:`MODES`)."""
        return str(self.controller.mode.value)

    def mode_code(self) -> int:
        """The mode as a ring sample carries it (index in :data:`MODES` + 1)."""
        return MODES.index(self.mode) + 1

    def step(self, position: Sequence[float], velocity: Sequence[float], device_t: float,
             driver_state: str) -> float:
        """The set-point for one sample, V (saturated by the law; the driver clamps again).

        Parameters
        ----------
        position, velocity : sequence of float
            The sample's angles (rad) and rates (rad/s), the joints in the plant's order.
        device_t : float
            The sample's device time, s.
        driver_state : str
            The driver's state after this sample: 'disarmed', 'armed' or 'fault'.
        """
        with self.lock:
            law = self.controller
            was, self._driver_state = self._driver_state, driver_state
            active = self.mode in ('swing_up', 'balance')
            if was == 'armed' and driver_state != 'armed' and active:
                law.enable(False)  # controller_node's hardware/state rule
                self.counts['law_idled_by_driver'] += 1
            previous, self._device_t = self._device_t, device_t
            if previous is not None:
                unseen = round((device_t - previous) / self.dt) - 1
                if unseen > 0:
                    self.counts['law_missed'] += unseen
                    law.missed(unseen)
            self.counts['law_samples'] += 1
            return float(law.update(np.array([*position, *velocity], dtype=float), self.dt))

    def enable(self, on: bool) -> str:
        """The controller's enable service: swing-up (clears the law's fault) or idle; the
        mode it is in after."""
        with self.lock:
            self.controller.enable(on)
            return self.mode

    def retune(self, new: Any) -> None:
        """New gains and laws (a controller built from changed parameters), the running state
        kept (SwitchingController.retune)."""
        with self.lock:
            self.controller.retune(new)
            self.counts['law_retunes'] += 1

    def report(self) -> dict[str, Any]:
        """Mode, fault reason and counters."""
        with self.lock:
            return {'law_mode': self.mode, 'law_fault_reason': self.controller.fault_reason,
                    **self.counts}
