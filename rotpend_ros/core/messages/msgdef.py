"""ROS 2 message definitions as MCAP ``ros2msg`` schemas, and the header stamp of raw CDR.

rosbag2 stores the schema of a topic as the text of its ``.msg`` file followed by the text of
every type it depends on, each introduced by a line of 80 ``=`` and ``MSG: pkg/Type``
(rosbag2_cpp's LocalMessageDefinitionSource).  Foxglove, PlotJuggler, ``ros2 bag`` and the
``rosbags`` reader all parse that form.  The ``.msg`` files are read from the ``share``
directories of the installed interface packages, as rosbag2 does; no ROS import is needed.
"""
from __future__ import annotations

import os
import re
import struct
import sys
from pathlib import Path
from typing import Iterable

#: the line that separates the definitions of dependent types (rosbag2's delimiter)
SEPARATOR = '=' * 80 + '\n'

PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

# The type of a field at the start of a line: 'pkg/Type[] name', 'Type[<=3] name', 'string<=5 x'
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z][A-Za-z0-9_/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+\S', re.M)
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$')


class DefinitionError(Exception):
    """A message type whose definition cannot be found or understood."""


def split_type(type_name: str) -> tuple[str, str]:
    """``'sensor_msgs/msg/JointState'`` or ``'sensor_msgs/JointState'`` -> (package, type).

    Raises
    ------
    DefinitionError
        The name is not a message type name.
    """
    m = _TYPE_NAME.match(type_name)
    if not m:
        raise DefinitionError(f'{type_name!r} is not a message type name (pkg/msg/Type)')
    return m.group(1), m.group(3)


def share_prefixes() -> list[Path]:
    """Install prefixes to search: ``AMENT_PREFIX_PATH``, then this interpreter's prefix.

    The ROS 2 wheels on PyPI install ``share/<pkg>`` under ``sys.prefix`` without setting
    ``AMENT_PREFIX_PATH``; a sourced ROS 2 workspace sets it.
    """
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return prefixes + [Path(sys.prefix)]


def find_msg_file(package: str, name: str, prefixes: Iterable[Path] | None = None) -> Path:
    """``<prefix>/share/<package>/msg/<name>.msg`` of the first prefix that has it.

    Raises
    ------
    DefinitionError
        No prefix has the file (the message names the prefixes searched).
    """
    searched = list(share_prefixes() if prefixes is None else prefixes)
    for prefix in searched:
        path = prefix / 'share' / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path
    raise DefinitionError(f'no definition of {package}/msg/{name}: {name}.msg not found under '
                          + ', '.join(str(p / 'share' / package / 'msg') for p in searched))


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Type``, in order of appearance."""
    out: list[str] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD_TYPE.match(line)
        if not m or '=' in line.split(None, 1)[1]:  # a constant: primitives only anyway
            continue
        field_type = m.group(1)
        if field_type in PRIMITIVES:
            continue
        if field_type == 'Header':  # ROS 1 shorthand, still accepted by rosidl
            field_type = 'std_msgs/Header'
        dep = field_type if '/' in field_type else f'{package}/{field_type}'
        pkg, typ = split_type(dep)
        dep = f'{pkg}/{typ}'
        if dep not in out:
            out.append(dep)
    return out


def full_definition(type_name: str, prefixes: Iterable[Path] | None = None) -> str:
    """The ``ros2msg`` schema text of ``type_name``: its .msg, then every dependency once.

    Parameters
    ----------
    type_name
        ``pkg/msg/Type`` (or ``pkg/Type``).
    prefixes
        Install prefixes to search (default :func:`share_prefixes`).

    Raises
    ------
    DefinitionError
        A definition file is missing, or the dependencies nest absurdly deep.
    """
    prefixes = list(share_prefixes() if prefixes is None else prefixes)
    seen: set[str] = set()

    def append(pkg: str, name: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionError(f'definition of {type_name} nests more than 50 types deep')
        text = find_msg_file(pkg, name, prefixes).read_text()
        result = text
        for dep in dependencies(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dpkg, dname = split_type(dep)
            result += '\n' + SEPARATOR + f'MSG: {dep}\n' + append(dpkg, dname, depth + 1)
        return result

    pkg, name = split_type(type_name)
    return append(pkg, name, 0)


def starts_with_header(definition: str) -> bool:
    """True when the first field of the top-level type is a ``std_msgs/Header``."""
    top = definition.split(SEPARATOR, 1)[0]
    for line in top.splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            return line.split()[0] in ('std_msgs/Header', 'Header')
    return False


def header_stamp_ns(cdr: bytes) -> int | None:
    """``header.stamp`` in ns of a serialised message whose first field is a Header.

    The stamp (``int32 sec, uint32 nanosec``) comes right after CDR's 4-byte encapsulation
    header, whose second byte gives the byte order.  Reading those 8 bytes directly avoids
    deserialising every message in the recorder's callback.  None for a buffer too short or
    a stamp before the epoch.
    """
    if len(cdr) < 12:
        return None
    order = '<' if cdr[1] & 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', cdr, 4)
    if sec < 0:
        return None
    return sec * 1_000_000_000 + nanosec
