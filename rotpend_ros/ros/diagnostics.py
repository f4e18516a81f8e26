"""diagnostic_msgs of the nodes: one status per node, named after it, for its rig."""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from rotpend_ros.core.config import RigConfig


def rig_text(node: Node, cfg: RigConfig) -> str:
    """The start-up description every node begins with: rig, hardware_id and sample rate."""
    return (f'{cfg.plant_type} rig (hardware_id {hardware_id(node, cfg)}), '
            f'{cfg.values["timing.sample_rate_hz"]:g} Hz')


def hardware_id(node: Node, cfg: RigConfig) -> str:
    """The rig a node serves: its plant type and namespace, e.g. ``furuta:/rig1``."""
    return f'{cfg.plant_type}:{node.get_namespace()}'


def diagnostic(node: Node, level: int, message: str, values: dict[str, Any],
               rig: str = '') -> DiagnosticArray:
    """One-status DiagnosticArray named after the node (fully qualified), for rig ``rig``."""
    status = DiagnosticStatus(level=level, name=node.get_fully_qualified_name(),
                              message=message, hardware_id=rig or node.get_name())
    status.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [status]
    return msg


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)
