"""Robot description (URDF) of a rig from its plant parameters, for robot_state_publisher, RViz
and Pinocchio; :func:`rotpend_ros.core.config.urdf_for` is a configured rig's.

The URDF is generated from the same plant parameters the simulator integrates, so its inertial
data are the model's: test/test_urdf_pinocchio.py loads it with Pinocchio and compares the mass
matrix, velocity forces and gravity with the plant at random states.  Frames (REP-103): z up,
the arm turns about +z; at zero arm angle the arm points along +x.

Joint names are joint_states' names (``plant.joint_names``) and every joint is continuous.  A
pendulum joint's axis is -x of its pivot frame, x pointing radially out along the arm: a
positive angle then carries the pendulum's top toward +y, the direction the pivot moves under
positive (counter-clockwise) arm motion -- the contract's sign convention.  Pendulum 0 is
upright: each rod is drawn along +z of its joint frame.

What a rigid-body tree cannot say directly is handled here, and stated in the file:

* serial rig: joint_states carries the outer rod's angle from the vertical (absolute, paper
  002), not relative to the inner rod.  A massless frame at the outer joint, joint
  ``pendulum1_level`` (a URDF *mimic* of ``pendulum1`` with multiplier -1), turns back to the
  arm's orientation, so ``pendulum2`` is the absolute angle and robot_state_publisher draws
  joint_states as published.  Viscous friction ``c2`` acts on the relative rate and is left out
  of the ``<dynamics>`` tags for that reason.
* parallel rig with ``plant.paper_inertia_terms: true``: the paper's model drops the rods'
  rotation about the vertical, which no rigid body does (it would need a rod with inertia about
  its pivot but none about the vertical); the URDF keeps the physical rods and says so.
* a rig's hub (Furuta rotor; the disc or arm of the double rigs) is known only by its inertia
  about the axis: the hub's mass sits on the axis, where it changes nothing in the joint-space
  dynamics; an equivalent mass is stated for engines that need one.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from rotpend_ros.core.plants.double_parallel import DoubleParallelParams
from rotpend_ros.core.plants.double_serial import DoubleSerialParams
from rotpend_ros.core.plants.furuta import FurutaParams

#: rod radius of the visual and collision cylinders, m (geometry only)
ROD_RADIUS = 0.006
#: arm radius of the visual and collision cylinders, m
ARM_RADIUS = 0.009
#: axis of every pendulum joint in its pivot frame (see module docstring)
PENDULUM_AXIS = (-1.0, 0.0, 0.0)


@dataclass
class Body:
    """One link's inertial data in its own frame (SI: kg, m, kg m^2)."""

    mass: float
    com: tuple[float, float, float]
    #: principal inertias about the centre of mass, along the link frame's axes
    inertia: tuple[float, float, float]


@dataclass
class Link:
    """A link with its parent joint and a simple cylinder or box for display and collision."""

    name: str
    body: Body | None
    parent: str
    joint: str
    joint_type: str
    origin: tuple[float, float, float]
    yaw: float = 0.0
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    #: ('cylinder', radius, length, centre xyz, rpy) or ('box', size xyz, centre xyz)
    shape: tuple | None = None
    colour: str = 'grey'
    damping: float | None = None
    friction: float | None = None
    mimic: tuple[str, float] | None = None
    comment: str = ''


@dataclass
class Description:
    """Everything the URDF says, before it is written as XML."""

    name: str
    links: list[Link]
    notes: list[str] = field(default_factory=list)


def _num(value: float) -> str:
    # repr round-trips a float exactly: the Pinocchio comparison is at 1e-9 relative.
    return repr(float(value))


def _rounded(value: float) -> float:
    # Equivalent hub masses carry no model information: six digits read better.
    return float(f'{value:.6g}')


def _vec(values: tuple[float, ...]) -> str:
    return ' '.join(_num(v) for v in values)


def _rod_shape(length: float) -> tuple:
    """Cylinder from the joint along +z (a pendulum rod)."""
    return ('cylinder', ROD_RADIUS, length, (0.0, 0.0, length / 2.0), (0.0, 0.0, 0.0))


def _arm_shape(length: float, back: float = 0.0) -> tuple:
    """Cylinder along +x from ``-back`` to ``length`` (an arm)."""
    return ('cylinder', ARM_RADIUS, length + back, ((length - back) / 2.0, 0.0, 0.0),
            (0.0, math.pi / 2.0, 0.0))


def _base(height: float) -> list[Link]:
    """A fixed column from the floor to the arm's axis (display only, no inertia)."""
    return [Link('base_link', None, '', '', '', (0.0, 0.0, 0.0),
                 shape=('cylinder', 0.02, height, (0.0, 0.0, height / 2.0), (0.0, 0.0, 0.0)),
                 colour='dark')]


def furuta(p: FurutaParams) -> Description:
    """Paper 001's arm and pendulum (plants/furuta.py; x2 pivot, y2 rod, z2 transverse)."""
    height = 2.0 * p.l21 + 0.1
    arm_izz = p.i1z + p.rotor_inertia
    links = _base(height) + [
        Link('arm_link', Body(p.m1, (p.l11, 0.0, 0.0), (0.0, arm_izz, arm_izz)),
             'base_link', 'arm', 'continuous', (0.0, 0.0, height),
             shape=_arm_shape(p.l1, max(0.0, -2.0 * p.l11)), colour='blue',
             damping=p.motor_viscous + p.arm_viscous,
             friction=p.motor_coulomb + p.arm_coulomb,
             comment='izz = i1z + rotor_inertia: the direct-drive rotor turns with the arm; '
                     'ixx, iyy do not enter the dynamics (the arm turns about z only)'),
        # Body axes: pivot axis x2 = link x (i2x), transverse z2 = link y (i2z), rod y2 =
        # link z (i2y).  The product of inertia I2xy is zero, as in the model.
        Link('pendulum_link', Body(p.m2, (0.0, 0.0, p.l21), (p.i2x, p.i2z, p.i2y)),
             'arm_link', 'pendulum', 'continuous', (p.l1, 0.0, 0.0), axis=PENDULUM_AXIS,
             shape=_rod_shape(2.0 * p.l21), colour='red',
             damping=p.pendulum_viscous, friction=p.pendulum_coulomb),
    ]
    return Description('rotpend_furuta', links)


def double_parallel(p: DoubleParallelParams) -> Description:
    """Paper 000's disc with two pendulums on its rim: pendulum 1 at +x, pendulum 2 at -x."""
    radius = p.disc_radius
    height = 2.0 * max(p.l1, p.l2) + 0.1
    # Equivalent mass of a uniform disc of inertia j0 and radius L (on the axis: no effect).
    disc_mass = _rounded(2.0 * p.j0 / radius ** 2)
    notes = []
    if p.paper_inertia_terms:
        notes.append('plant.paper_inertia_terms is true: the model drops the rods\' '
                     'J_j sin^2(b_j) a_dot^2 / 2 (paper 000 eq 2), which no rigid body does; '
                     'this URDF has the physical rods, so its M00 exceeds the model\'s by '
                     'J_1 sin^2 b_1 + J_2 sin^2 b_2')
    links = _base(height) + [
        Link('disc_link', Body(disc_mass, (0.0, 0.0, 0.0), (p.j0 / 2.0, p.j0 / 2.0, p.j0)),
             'base_link', 'arm', 'continuous', (0.0, 0.0, height),
             shape=('cylinder', radius, 0.01, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), colour='blue',
             damping=p.c0, friction=p.disc_coulomb,
             comment=f'disc J_0 = {_num(p.j0)} (rotor included); mass {_num(disc_mass)} kg is '
                     'a uniform disc\'s equivalent, on the axis (no effect on the dynamics)'),
    ]
    for index, (mass, length, centroidal, yaw) in enumerate(
            ((p.m1, p.l1, p.j1, 0.0), (p.m2, p.l2, p.j2, math.pi)), start=1):
        # Thin rod: J_j about the pivot axis and the transverse axis, none about its own axis.
        links.append(Link(
            f'pendulum{index}_link', Body(mass, (0.0, 0.0, length), (centroidal, centroidal, 0.0)),
            'disc_link', f'pendulum{index}', 'continuous',
            (radius * math.cos(yaw), radius * math.sin(yaw), 0.0), yaw=yaw, axis=PENDULUM_AXIS,
            shape=_rod_shape(2.0 * length), colour='red' if index == 1 else 'orange',
            damping=(p.c1, p.c2)[index - 1], friction=p.pendulum_coulomb))
    return Description('rotpend_double_parallel', links, notes)


def double_serial(p: DoubleSerialParams) -> Description:
    """Paper 002's arm, inner rod, encoder and outer rod (absolute outer angle via a mimic)."""
    height = p.link1 + 2.0 * p.l2 + 0.1
    # Equivalent mass of a uniform bar centred on the axis, 2 L0 long, of inertia j0.
    arm_mass = _rounded(3.0 * p.j0 / p.l0 ** 2)
    links = _base(height) + [
        Link('arm_link', Body(arm_mass, (0.0, 0.0, 0.0), (0.0, p.j0, p.j0)),
             'base_link', 'arm', 'continuous', (0.0, 0.0, height),
             shape=_arm_shape(p.l0, p.l0), colour='blue', damping=p.c0, friction=p.arm_coulomb,
             comment=f'arm j0 = {_num(p.j0)} (hub and rotor included); mass '
                     f'{_num(arm_mass)} kg is a centred uniform bar\'s equivalent, on the axis '
                     '(no effect on the dynamics)'),
        Link('pendulum1_link', Body(p.m1, (0.0, 0.0, p.l1), (p.j1, p.j1, 0.0)),
             'arm_link', 'pendulum1', 'continuous', (p.l0, 0.0, 0.0), axis=PENDULUM_AXIS,
             shape=_rod_shape(p.link1), colour='red', damping=p.c1, friction=p.rod_coulomb),
        # The encoder between the rods is a point mass mb at the outer joint.
        Link('encoder_link', Body(p.mb, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
             'pendulum1_link', 'pendulum1_level', 'continuous', (0.0, 0.0, p.link1),
             axis=PENDULUM_AXIS, mimic=('pendulum1', -1.0),
             shape=('box', (0.03, 0.03, 0.03), (0.0, 0.0, 0.0)), colour='dark',
             comment='mimic -pendulum1: level with the arm again, so that pendulum2 is the '
                     'outer rod\'s absolute angle as on joint_states (paper 002)'),
        Link('pendulum2_link', Body(p.m2, (0.0, 0.0, p.l2), (p.j2, p.j2, 0.0)),
             'encoder_link', 'pendulum2', 'continuous', (0.0, 0.0, 0.0), axis=PENDULUM_AXIS,
             shape=_rod_shape(2.0 * p.l2), colour='orange',
             comment='friction c2 acts on pendulum2 - pendulum1 (the physical joint): no '
                     '<dynamics> tag here'),
    ]
    return Description('rotpend_double_serial', links)


BUILDERS = {'furuta': furuta, 'double_parallel': double_parallel,
            'double_serial': double_serial}

COLOURS = {'grey': (0.6, 0.6, 0.6, 1.0), 'dark': (0.2, 0.2, 0.2, 1.0),
           'blue': (0.1, 0.3, 0.8, 1.0), 'red': (0.8, 0.1, 0.1, 1.0),
           'orange': (0.9, 0.5, 0.1, 1.0)}


def _geometry(parent: ET.Element, tag: str, link: Link) -> None:
    element = ET.SubElement(parent, tag)
    shape = link.shape
    if shape[0] == 'cylinder':
        _, radius, length, xyz, rpy = shape
        ET.SubElement(element, 'origin', xyz=_vec(xyz), rpy=_vec(rpy))
        ET.SubElement(ET.SubElement(element, 'geometry'), 'cylinder',
                      radius=_num(radius), length=_num(length))
    else:
        _, size, xyz = shape
        ET.SubElement(element, 'origin', xyz=_vec(xyz), rpy='0 0 0')
        ET.SubElement(ET.SubElement(element, 'geometry'), 'box', size=_vec(size))
    if tag == 'visual':
        ET.SubElement(element, 'material', name=link.colour)


#: ros2_control's topic-based system (ros-controls' joint_state_topic_hardware_interface; the
#: same component was PickNik's ``topic_based_ros2_control/TopicBasedSystem``)
TOPIC_SYSTEM_PLUGIN = 'joint_state_topic_hardware_interface/JointStateTopicSystem'


def ros2_control_block(name: str, joint_names: tuple[str, ...], effort_limit: float,
                       joint_states_topic: str = 'joint_states',
                       joint_commands_topic: str = 'joint_commands') -> ET.Element:
    """The ``<ros2_control>`` element that runs a rig through the topic-based system.

    Parameters
    ----------
    name : str
        The system's name.
    joint_names : tuple of str
        joint_states' names, arm first: the arm gets the one command interface (effort), every
        joint the position and velocity state interfaces (the arm also effort).
    effort_limit : float
        Largest arm torque at standstill (the actuator at its voltage limit), N m: the effort
        command interface's min/max.
    joint_states_topic, joint_commands_topic : str
        The component's topics (relative names resolve in the controller manager's namespace).
    """
    block = ET.Element('ros2_control', name=name, type='system')
    block.append(ET.Comment(
        ' The rig publishes joint_states and reads joint_commands (io.command_input: '
        'joint_commands on simulator_node / driver_node). A threshold below zero makes the '
        'component publish every cycle: with the default 1e-5 it skips a cycle when its summed '
        '|state - command| is below it (|positions| at a balance on the arm zero, or |arm '
        'effort estimate - effort command| at a steady command, by release), and the driver\'s '
        'command watchdog trips. '))
    hardware = ET.SubElement(block, 'hardware')
    ET.SubElement(hardware, 'plugin').text = TOPIC_SYSTEM_PLUGIN
    for key, value in (('joint_states_topic', joint_states_topic),
                       ('joint_commands_topic', joint_commands_topic),
                       ('trigger_joint_command_threshold', '-1.0')):
        ET.SubElement(hardware, 'param', name=key).text = value
    for k, joint_name in enumerate(joint_names):
        joint = ET.SubElement(block, 'joint', name=joint_name)
        if k == 0:
            command = ET.SubElement(joint, 'command_interface', name='effort')
            ET.SubElement(command, 'param', name='min').text = _num(-effort_limit)
            ET.SubElement(command, 'param', name='max').text = _num(effort_limit)
        for interface in ('position', 'velocity') + (('effort',) if k == 0 else ()):
            ET.SubElement(joint, 'state_interface', name=interface)
    return block


def to_xml(description: Description, source: str = '',
           ros2_control: ET.Element | None = None) -> str:
    """The URDF text of a description (``source`` names the config in a header comment),
    with a ``<ros2_control>`` element appended if one is given."""
    robot = ET.Element('robot', name=description.name)
    header = ('Generated by `ros2 run rotpend_ros urdf` from ' + (source or 'a rig config')
              + ': do not edit. Joint names are joint_states\' names; pendulum 0 = upright, '
                'positive tilts the top toward positive arm motion.')
    robot.append(ET.Comment(' ' + header + ' '))
    for note in description.notes:
        robot.append(ET.Comment(' NOTE: ' + note + ' '))
    for name, rgba in COLOURS.items():
        ET.SubElement(ET.SubElement(robot, 'material', name=name), 'color', rgba=_vec(rgba))
    for link in description.links:
        if link.comment:
            robot.append(ET.Comment(' ' + link.comment + ' '))
        element = ET.SubElement(robot, 'link', name=link.name)
        if link.body is not None:
            inertial = ET.SubElement(element, 'inertial')
            ET.SubElement(inertial, 'origin', xyz=_vec(link.body.com), rpy='0 0 0')
            ET.SubElement(inertial, 'mass', value=_num(link.body.mass))
            ixx, iyy, izz = link.body.inertia
            ET.SubElement(inertial, 'inertia', ixx=_num(ixx), ixy='0', ixz='0', iyy=_num(iyy),
                          iyz='0', izz=_num(izz))
        if link.shape is not None:
            _geometry(element, 'visual', link)
            _geometry(element, 'collision', link)
        if not link.joint:
            continue
        joint = ET.SubElement(robot, 'joint', name=link.joint, type=link.joint_type)
        ET.SubElement(joint, 'parent', link=link.parent)
        ET.SubElement(joint, 'child', link=link.name)
        ET.SubElement(joint, 'origin', xyz=_vec(link.origin), rpy=_vec((0.0, 0.0, link.yaw)))
        ET.SubElement(joint, 'axis', xyz=_vec(link.axis))
        if link.mimic is not None:
            ET.SubElement(joint, 'mimic', joint=link.mimic[0], multiplier=_num(link.mimic[1]),
                          offset='0')
        if link.damping is not None:
            ET.SubElement(joint, 'dynamics', damping=_num(link.damping),
                          friction=_num(link.friction or 0.0))
    if ros2_control is not None:
        robot.append(ros2_control)
    ET.indent(robot, space='  ')
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding='unicode') + '\n'
