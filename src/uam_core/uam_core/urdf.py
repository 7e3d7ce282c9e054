"""The robot description: a URDF of the aerial manipulator generated from config/uam.yaml.

The YAML stays the one source of truth; this module only writes it out in the form the ROS
tools read (robot_state_publisher, RViz, Foxglove) and Pinocchio builds the plant's model
from (uam_core.model). Frames follow REP-103 (x forward, z up, metres, radians) and REP-105
(``base_link`` is the UAV body frame at its centre of mass; the floating base world ->
base_link is not in the URDF, it is the state, sent as TF).

Tree::

    base_link (UAV: mass, inertia; body box and four rotor arms)
      rotor_mount_<i> (fixed) -> rotor<i>    i = 1..4, '+' layout of uam_core.plant.Mixer
      q1 (revolute, arm.joint1_axis, at arm.base_offset) -> link1
        q2 (revolute, arm.joint2_axis, at link_direction * link_length) -> link2
          end_effector_mount (fixed, at link_direction * link_length) -> end_effector

Joint names equal the JointState names of /uam/joint_states (q1, q2) and the link names
the rotor names of /uam/rotor_speeds (rotor1..rotor4). Each link is a rod from its joint
along ``arm.link_direction`` with its centre of mass at half its length (docs/design.md
section 5). The geometry (box, cylinders, sphere: no meshes) is for display only and is
sized from the rotor arm and link lengths; only the inertial elements carry dynamics.
Numbers are written with Python's shortest round-trip repr, so a parser reads back the
very floats computed here.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from .physical import PhysicalParams

BASE_LINK = 'base_link'
JOINTS = ('q1', 'q2')
LINKS = ('link1', 'link2')
END_EFFECTOR = 'end_effector'
# Rotor i of the mixer: 1 on +x_B, 2 on +y_B, 3 on -x_B, 4 on -y_B.
ROTOR_DIRECTIONS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
ROTORS = tuple(f'rotor{i}' for i in range(1, 5))
# The parameters give no joint limits and the plant enforces none: the URDF states one
# turn either way, and effort and velocity limits too large to matter (URDF requires them).
JOINT_LOWER, JOINT_UPPER = -math.pi, math.pi
UNLIMITED = 1.0e9

_COLOURS = {'body': (0.3, 0.3, 0.35, 1.0), 'rotor_front': (0.85, 0.2, 0.2, 0.8),
            'rotor': (0.2, 0.2, 0.2, 0.8), 'arm': (0.95, 0.55, 0.1, 1.0),
            'end_effector': (0.1, 0.7, 0.3, 1.0)}


def unit(v, name: str) -> np.ndarray:
    """`v` scaled to length 1.

    :param v: a 3-vector.
    :param name: the parameter key, for the error message.
    :return: a float array of norm 1.
    :raises ValueError: naming ``name`` if |v| < 1e-9.
    """
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ValueError(f'{name}: axis must not be zero')
    return v / n


def rod_inertia(mass: float, length: float, inertia_joint: float, inertia_axial: float,
                direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A link as a rod from its joint along `direction` (docs/design.md section 5).

    :param mass: the link's mass [kg].
    :param length: its length [m].
    :param inertia_joint: its inertia about an axis through the joint normal to the rod [kg m^2].
    :param inertia_axial: its inertia about the rod's own axis [kg m^2].
    :param direction: a unit 3-vector in the link frame.
    :return: (centre of mass [m] in the link frame, 3x3 inertia [kg m^2] about it).
    :raises ValueError: (naming arm.link_inertia_joint) if the inertia about the centre of mass
        would not be positive.
    """
    com = direction * (length / 2.0)
    i_com = inertia_joint - mass * (length / 2.0) ** 2  # parallel-axis theorem
    if i_com <= 0.0:
        raise ValueError('arm.link_inertia_joint: smaller than m (L/2)^2, not a physical link')
    # i_com about axes normal to the rod, inertia_axial about the rod.
    rot = np.eye(3) * i_com + np.outer(direction, direction) * (inertia_axial - i_com)
    return com, rot


def _num(x: float) -> str:
    return repr(float(x) + 0.0)  # + 0.0: no '-0.0'


def _vec(v) -> str:
    return ' '.join(_num(x) for x in v)


def _rpy_z_onto(d: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of a rotation taking z onto the unit vector d (cylinder axes)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s, c = np.linalg.norm(axis), float(np.dot(z, d))
    if s < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])  # pi about x
    else:
        k = axis / s
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        R = np.eye(3) + s * K + (1.0 - c) * K @ K
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    return (math.atan2(R[2, 1], R[2, 2]), math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
            math.atan2(R[1, 0], R[0, 0]))


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, 'origin', xyz=_vec(xyz), rpy=_vec(rpy))


def _visual(link: ET.Element, name: str, shape: str, size: dict, colour: str,
            xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    vis = ET.SubElement(link, 'visual', name=name)
    _origin(vis, xyz, rpy)
    geom = ET.SubElement(vis, 'geometry')
    ET.SubElement(geom, shape, {k: _vec(v) if isinstance(v, tuple) else _num(v)
                                for k, v in size.items()})
    ET.SubElement(vis, 'material', name=colour)


def _inertial(link: ET.Element, mass: float, com, inertia: np.ndarray) -> None:
    el = ET.SubElement(link, 'inertial')
    _origin(el, com)
    ET.SubElement(el, 'mass', value=_num(mass))
    J = np.asarray(inertia, dtype=float)
    ET.SubElement(el, 'inertia', ixx=_num(J[0, 0]), ixy=_num(J[0, 1]), ixz=_num(J[0, 2]),
                  iyy=_num(J[1, 1]), iyz=_num(J[1, 2]), izz=_num(J[2, 2]))


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, xyz,
           axis=None) -> None:
    j = ET.SubElement(robot, 'joint', name=name, type=kind)
    _origin(j, xyz)
    ET.SubElement(j, 'parent', link=parent)
    ET.SubElement(j, 'child', link=child)
    if axis is not None:
        ET.SubElement(j, 'axis', xyz=_vec(axis))
        ET.SubElement(j, 'limit', lower=_num(JOINT_LOWER), upper=_num(JOINT_UPPER),
                      effort=_num(UNLIMITED), velocity=_num(UNLIMITED))


def urdf_element(phys: PhysicalParams, uav_inertial: bool = True,
                 name: str = 'uam') -> ET.Element:
    """The robot description as an ElementTree ``<robot>`` element.

    :param phys: the physical parameters (uam_core.physical.PhysicalParams).
    :param uav_inertial: False to leave base_link without its inertial element (the arm alone on a
        moving base, as the paper plant's coupling needs it).
    :param name: the robot's name.
    :return: the ``<robot>`` element.
    :raises ValueError: naming the parameter for a zero axis or link direction, or a link inertia
        below m (L/2)^2.
    """
    uav, arm = phys.uav, phys.arm
    l, L = uav.rotor_arm_length, arm.link_length
    direction = unit(arm.link_direction, 'arm.link_direction')
    axes = (unit(arm.joint1_axis, 'arm.joint1_axis'), unit(arm.joint2_axis, 'arm.joint2_axis'))
    com, rod = rod_inertia(arm.link_mass, L, arm.link_inertia_joint, arm.link_inertia_axial,
                           direction)
    robot = ET.Element('robot', name=name)
    robot.append(ET.Comment(' generated from config/uam.yaml by uam_core.urdf (`uam urdf`): '
                            'edit the YAML, not this file. No joint limits are configured; '
                            'the plant enforces none. '))
    for colour, rgba in _COLOURS.items():
        ET.SubElement(ET.SubElement(robot, 'material', name=colour), 'color', rgba=_vec(rgba))

    body = ET.SubElement(robot, 'link', name=BASE_LINK)
    if uav_inertial:
        _inertial(body, uav.mass, (0.0, 0.0, 0.0), np.diag(uav.inertia))
    _visual(body, 'body', 'box', {'size': (0.4 * l, 0.4 * l, 0.16 * l)}, 'body')
    for i, (cx, cy) in enumerate(ROTOR_DIRECTIONS):
        _visual(body, f'rotor_arm{i + 1}', 'cylinder', {'radius': 0.04 * l, 'length': l},
                'body', (cx * l / 2, cy * l / 2, 0.0), (0.0, math.pi / 2, math.atan2(cy, cx)))
    for i, (cx, cy) in enumerate(ROTOR_DIRECTIONS):
        rotor = ET.SubElement(robot, 'link', name=ROTORS[i])
        _visual(rotor, 'disc', 'cylinder', {'radius': 0.4 * l, 'length': 0.02 * l},
                'rotor_front' if i == 0 else 'rotor', (0.0, 0.0, 0.06 * l))
        _joint(robot, f'rotor_mount{i + 1}', 'fixed', BASE_LINK, ROTORS[i], (cx * l, cy * l, 0.0))

    rpy = _rpy_z_onto(direction)
    parents = (BASE_LINK, LINKS[0])
    places = (np.asarray(arm.base_offset, dtype=float), direction * L)
    for k in range(2):
        link = ET.SubElement(robot, 'link', name=LINKS[k])
        _inertial(link, arm.link_mass, com, rod)
        _visual(link, 'rod', 'cylinder', {'radius': L / 25.0, 'length': L}, 'arm', com, rpy)
        _joint(robot, JOINTS[k], 'revolute', parents[k], LINKS[k], places[k], axes[k])
    ee = ET.SubElement(robot, 'link', name=END_EFFECTOR)
    _visual(ee, 'tool', 'sphere', {'radius': L / 10.0}, 'end_effector')
    _joint(robot, 'end_effector_mount', 'fixed', LINKS[1], END_EFFECTOR, direction * L)
    return robot


def robot_description(phys: PhysicalParams, uav_inertial: bool = True) -> str:
    """The URDF text (UTF-8, with an XML declaration), as /robot_description carries it.

    :param phys: the physical parameters (uam_core.physical.PhysicalParams).
    :param uav_inertial: False to leave base_link without its inertial element.
    :return: the document as a string.
    :raises ValueError: as :func:`urdf_element`.
    """
    root = urdf_element(phys, uav_inertial)
    ET.indent(root, space='  ')
    text = ET.tostring(root, encoding='unicode')
    return '<?xml version="1.0" encoding="utf-8"?>\n' + text + '\n'
