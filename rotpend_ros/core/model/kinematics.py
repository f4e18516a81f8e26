"""The frames of a robot description at given joint angles: one transform per URDF joint,
parent link to child link, as TF and Foxglove's FrameTransform carry them.

A URDF joint places its child link at ``origin`` (xyz, then roll-pitch-yaw about the fixed x,
y, z axes) in the parent link's frame, then moves it by the joint value: a rotation about
``axis`` (revolute, continuous) or a translation along it (prismatic); a ``<mimic>`` joint's
value is ``multiplier * q[joint] + offset``.  This is what robot_state_publisher computes; the
live view (nodes/live_node.py) sends these transforms beside the URDF so that a viewer draws
the rig as joint_states say.

Written here rather than taken from a kinematics library: a rig has two to four joints of
three kinds, the URDF is read with the standard library's XML parser, and the per-sample cost
(a few quaternion products in plain floats) stays far below a library's model update.
Quaternions are ``(x, y, z, w)``, the order of ROS and Foxglove messages.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Mapping, Sequence

Vector = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]

#: joint types a rig's URDF may use here
MOVING = ('revolute', 'continuous', 'prismatic')
SUPPORTED = MOVING + ('fixed',)


class KinematicsError(ValueError):
    """A URDF this module cannot turn into transforms; the message names the joint."""


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF (SI: m, rad).

    ``mimic`` is ``(joint, multiplier, offset)`` for a ``<mimic>`` joint, else None.
    """

    name: str
    joint_type: str
    parent: str
    child: str
    xyz: Vector
    rpy: Vector
    axis: Vector
    mimic: tuple[str, float, float] | None = None


@dataclass(frozen=True)
class Transform:
    """The child link's frame in the parent link's: translation (m), rotation (x, y, z, w)."""

    parent: str
    child: str
    translation: Vector
    rotation: Quaternion


def _floats(text: str | None, default: Vector, where: str) -> Vector:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise KinematicsError(f'{where}: {text!r} is not three numbers') from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise KinematicsError(f'{where}: {text!r} is not three finite numbers')
    return values  # type: ignore[return-value]


def urdf_joints(urdf: str) -> list[UrdfJoint]:
    """The joints of a URDF text, in document order.

    Raises
    ------
    KinematicsError
        Not XML, a joint type other than revolute, continuous, prismatic or fixed, a missing
        parent or child, or an origin / axis that is not three finite numbers.
    """
    try:
        robot = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise KinematicsError(f'the URDF is not XML: {err}') from None
    joints = []
    for element in robot.iter('joint'):
        name = element.get('name', '')
        where = f'joint {name!r}'
        joint_type = element.get('type', '')
        if joint_type not in SUPPORTED:
            raise KinematicsError(f'{where}: type {joint_type!r} is not one of '
                                  + ', '.join(SUPPORTED))
        parent, child = element.find('parent'), element.find('child')
        if parent is None or child is None or not parent.get('link') or not child.get('link'):
            raise KinematicsError(f'{where}: needs <parent link=...> and <child link=...>')
        origin = element.find('origin')
        xyz = _floats(origin.get('xyz') if origin is not None else None, (0.0, 0.0, 0.0),
                      f'{where} origin xyz')
        rpy = _floats(origin.get('rpy') if origin is not None else None, (0.0, 0.0, 0.0),
                      f'{where} origin rpy')
        axis_element = element.find('axis')
        axis = _floats(axis_element.get('xyz') if axis_element is not None else None,
                       (1.0, 0.0, 0.0), f'{where} axis')  # the URDF default axis is x
        norm = math.sqrt(sum(a * a for a in axis))
        if joint_type in MOVING and norm == 0.0:
            raise KinematicsError(f'{where}: axis is zero')
        if norm > 0.0:
            axis = (axis[0] / norm, axis[1] / norm, axis[2] / norm)
        mimic_element = element.find('mimic')
        mimic = None
        if mimic_element is not None:
            mimic = (mimic_element.get('joint', ''),
                     float(mimic_element.get('multiplier', '1')),
                     float(mimic_element.get('offset', '0')))
        joints.append(UrdfJoint(name, joint_type, parent.get('link'), child.get('link'),
                                xyz, rpy, axis, mimic))
    return joints


def quaternion_multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """The Hamilton product ``a b`` (rotate by ``b``, then by ``a``), (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quaternion_from_rpy(rpy: Vector) -> Quaternion:
    """URDF roll-pitch-yaw (rad, about the fixed x, y, z axes: R = Rz(yaw) Ry(pitch) Rx(roll))
    as a unit quaternion."""
    return quaternion_multiply(
        quaternion_multiply(axis_angle((0.0, 0.0, 1.0), rpy[2]),
                            axis_angle((0.0, 1.0, 0.0), rpy[1])),
        axis_angle((1.0, 0.0, 0.0), rpy[0]))


def axis_angle(axis: Vector, angle: float) -> Quaternion:
    """The rotation by ``angle`` (rad) about the unit vector ``axis``."""
    s = math.sin(0.5 * angle)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle))


def rotate(q: Quaternion, v: Vector) -> Vector:
    """The vector ``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    return (v[0] + 2.0 * (w * cx + y * cz - z * cy),
            v[1] + 2.0 * (w * cy + z * cx - x * cz),
            v[2] + 2.0 * (w * cz + x * cy - y * cx))


class JointFrames:
    """The transforms of every joint of a URDF from joint_states' positions.

    Parameters
    ----------
    urdf : str
        The robot description (e.g. :func:`rotpend_ros.core.config.urdf_for`).
    joint_names : sequence of str
        The names of the positions passed to :meth:`transforms`, in that order (joint_states'
        names); every moving joint of the URDF must be one of them or mimic one.

    Raises
    ------
    KinematicsError
        See :func:`urdf_joints`; also a moving joint that is not in ``joint_names`` and
        mimics none of them.
    """

    def __init__(self, urdf: str, joint_names: Sequence[str]) -> None:
        self.joints = urdf_joints(urdf)
        self.joint_names = tuple(joint_names)
        index = {name: k for k, name in enumerate(self.joint_names)}
        self._plan: list[tuple[UrdfJoint, Quaternion, int, float, float]] = []
        for joint in self.joints:
            source, multiplier, offset = joint.name, 1.0, 0.0
            if joint.mimic is not None:
                source, multiplier, offset = joint.mimic
            if joint.joint_type == 'fixed':
                k = -1
            elif source in index:
                k = index[source]
            else:
                raise KinematicsError(f'joint {joint.name!r}: {source!r} is not one of the '
                                      f'joint names {list(self.joint_names)}')
            self._plan.append((joint, quaternion_from_rpy(joint.rpy), k, multiplier, offset))

    def values(self, positions: Sequence[float]) -> dict[str, float]:
        """Each moving joint's value (rad or m) for ``positions`` (mimic joints included)."""
        return {joint.name: multiplier * positions[k] + offset
                for joint, _, k, multiplier, offset in self._plan if k >= 0}

    def transforms(self, positions: Sequence[float] | Mapping[str, float]) -> list[Transform]:
        """One transform per URDF joint, in the URDF's order.

        Parameters
        ----------
        positions : sequence of float, or mapping of name to float
            Joint positions (rad; m for a prismatic joint) in ``joint_names`` order, or by name.
        """
        if isinstance(positions, Mapping):
            positions = [positions[name] for name in self.joint_names]
        out = []
        for joint, origin, k, multiplier, offset in self._plan:
            rotation, translation = origin, joint.xyz
            if k >= 0:
                value = multiplier * positions[k] + offset
                if joint.joint_type == 'prismatic':
                    shift = rotate(origin, joint.axis)
                    translation = (translation[0] + value * shift[0],
                                   translation[1] + value * shift[1],
                                   translation[2] + value * shift[2])
                else:
                    rotation = quaternion_multiply(origin, axis_angle(joint.axis, value))
            out.append(Transform(joint.parent, joint.child, translation, rotation))
        return out
