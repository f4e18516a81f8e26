"""driver_node as the rig process's ROS face (``driver.io: process``): the RigClient it
configures in place of the I/O thread (core/rig/client.py)."""
from __future__ import annotations

from typing import Any

from rotpend_ros.core.rig.client import RigClient


def rig_face(node: Any) -> RigClient:
    """A RigClient for driver_node ``node``: every sample of the ring to its
    ``publish_sample``, the rig's warnings to its log, and each fault to its log and, at once,
    to /diagnostics (a rig process that dies is reported within the reader's wake-up, not at
    the next 1 Hz tick); with driver.control in_loop, each sample's set-point and law mode
    to its ``publish_law``."""
    logger = node.get_logger()

    def on_fault(text: str) -> None:
        logger.error(text)
        if node.loop is not None:
            node.publish_diagnostics()

    return RigClient(node.cfg.resolved_values(), node.publish_sample, warn=logger.warning,
                     error=on_fault, on_law=node.publish_law)
