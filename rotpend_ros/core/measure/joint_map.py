"""joint_states into the contract state vector, checked (the other way, a sample into the
message simulator_node and driver_node publish, is core/messages/cdr.JointStateEncoder)."""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from rotpend_ros.core.plants.base import Array


class JointMap:
    """Orders position/velocity by the plant's joint names; refuses malformed samples.

    Works on any object with ``name``, ``position`` and ``velocity`` sequences (a JointState).
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self.last: Array | None = None
        self._order: tuple[int, ...] | None = None
        self._seen_names: tuple[str, ...] | None = None

    def state(self, msg: Any) -> Array | None:
        """[positions, velocities] in contract order, or None if the sample is unusable."""
        names = tuple(msg.name)
        if names != self._seen_names:
            if sorted(names) != sorted(self.joint_names):
                return None
            self._order = tuple(names.index(j) for j in self.joint_names)
            self._seen_names = names
        n = len(self.joint_names)
        if len(msg.position) != n or len(msg.velocity) != n:
            return None
        pos, vel = msg.position, msg.velocity
        x = np.array([pos[i] for i in self._order] + [vel[i] for i in self._order])
        if not all(math.isfinite(v) for v in x):
            return None
        self.last = x
        return x
