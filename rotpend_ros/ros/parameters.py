"""Node parameters from the core schema: descriptors with ranges and units, and the check
that rejects unknown keys (rclpy itself ignores them)."""
from __future__ import annotations

import array
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.node import Node

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.schema import ParamSpec

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_DOUBLE_ARRAY}


def override_values(node: Node) -> dict[str, Any]:
    """The parameter overrides given to ``node`` (params files, -p), as plain values.

    rclpy keeps them in ``Node._parameter_overrides``; reading them lets the core schema
    reject unknown keys, which rclpy itself silently ignores.
    """
    out = {}
    for name, param in node._parameter_overrides.items():  # noqa: SLF001 (see docstring)
        value = param.value
        out[name] = list(value) if isinstance(value, (array.array, tuple)) else value
    return out


def descriptor(s: ParamSpec) -> ParameterDescriptor:
    """ROS descriptor with description, unit, range and read-only flag of a schema entry."""
    text = s.description + (f' [{s.unit}]' if s.unit else '')
    if s.choices:
        text += ' (' + ', '.join(s.choices) + ')'
    d = ParameterDescriptor(description=text, read_only=s.read_only,
                            type=_TYPES[type(s.default)])
    if isinstance(s.default, float) and (s.low is not None or s.high is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(s.low if s.low is not None else -1e300),
            to_value=float(s.high if s.high is not None else 1e300), step=0.0)]
    elif isinstance(s.default, int) and not isinstance(s.default, bool) and s.low is not None:
        d.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
    return d


def declare_config(node: Node, sections: Sequence[str] | Callable[[RigConfig], Sequence[str]]
                   ) -> RigConfig:
    """Validate all overrides against the schema and declare this node's sections
    (``sections`` may depend on the values: a callable of the validated RigConfig).

    Raises
    ------
    ConfigError
        Unknown key or invalid value (the message names the key and the allowed range).
    """
    cfg = RigConfig(override_values(node))
    if callable(sections):
        sections = sections(cfg)
    resolved = cfg.resolved_values()
    for s in cfg.specs:
        if s.name.split('.')[0] in sections:
            node.declare_parameter(s.name, resolved[s.name], descriptor(s), ignore_override=True)
    return cfg
