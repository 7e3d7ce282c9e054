"""The TF tree of the vehicle: the transforms robot_state_publisher would send for the URDF.

Frames (REP-105 names, the links of uam_core.urdf): ``world`` -> ``base_link`` from the
state (the floating base: position and orientation of the UAV body), ``base_link`` ->
``link1`` -> ``link2`` from the joint angles (rotations about the configured joint axes),
and the fixed ones, ``base_link`` -> ``rotor1..4`` and ``link2`` -> ``end_effector``, which
go to /tf_static once. A transform is (parent, child, translation xyz [m], rotation as a
unit quaternion xyzw) of the child frame in the parent frame, as
geometry_msgs/TransformStamped carries it. Plain numpy: no Pinocchio, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import urdf
from .physical import PhysicalParams

WORLD = 'world'


@dataclass(frozen=True)
class Transform:
    """One frame's pose in its parent: translation [m] and unit quaternion (x y z w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]  # m, child origin in the parent frame
    rotation: tuple[float, float, float, float]  # unit quaternion x y z w


def axis_angle_quat(axis: np.ndarray, angle: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation by `angle` [rad] about the unit `axis`.

    :param axis: the unit axis (3,).
    :param angle: the rotation angle [rad].
    :return: (x, y, z, w).
    """
    s = math.sin(0.5 * angle)
    return (float(axis[0]) * s, float(axis[1]) * s, float(axis[2]) * s, math.cos(0.5 * angle))


class TfTree:
    """The transforms of one vehicle (its geometry from the physical parameters).

    :param phys: the vehicle's physical parameters (uam_core.physical.PhysicalParams).
    :raises ValueError: naming the key, for a zero joint axis or link direction.
    """

    def __init__(self, phys: PhysicalParams):
        arm = phys.arm
        self._axes = (urdf.unit(arm.joint1_axis, 'arm.joint1_axis'),
                      urdf.unit(arm.joint2_axis, 'arm.joint2_axis'))
        tip = urdf.unit(arm.link_direction, 'arm.link_direction') * arm.link_length
        self._offsets = (tuple(float(x) for x in arm.base_offset), tuple(float(x) for x in tip))
        arm_length = phys.uav.rotor_arm_length
        identity = (0.0, 0.0, 0.0, 1.0)
        self.static = [Transform(urdf.BASE_LINK, rotor, (cx * arm_length, cy * arm_length, 0.0),
                                 identity)
                       for rotor, (cx, cy) in zip(urdf.ROTORS, urdf.ROTOR_DIRECTIONS)]
        self.static.append(Transform(urdf.LINKS[1], urdf.END_EFFECTOR, self._offsets[1],
                                     identity))
        # the moving transforms, in the order moving() gives them
        self.moving_frames = ((WORLD, urdf.BASE_LINK), (urdf.BASE_LINK, urdf.LINKS[0]),
                              (urdf.LINKS[0], urdf.LINKS[1]))

    def moving(self, position: Sequence[float], orientation: Sequence[float],
               joints: Sequence[float]) -> list[tuple[float, ...]]:
        """Return the moving transforms as 7 floats each (translation xyz, rotation xyzw).

        In the order of ``moving_frames``: world -> base_link, base_link -> link1, link1
        -> link2.

        :param position: base_link's position in the world [m].
        :param orientation: its unit quaternion xyzw (as /uam/odom carries it).
        :param joints: (q1, q2) [rad].
        :return: three tuples of 7 floats (translation [m], rotation xyzw).
        """
        (a1, a2), (o1, o2) = self._axes, self._offsets
        return [(*position, *orientation), (*o1, *axis_angle_quat(a1, joints[0])),
                (*o2, *axis_angle_quat(a2, joints[1]))]

    def transforms(self, position, orientation, joints) -> list[Transform]:
        """:meth:`moving` as Transform records (same parameters).

        :param position: base_link's position in the world [m].
        :param orientation: its unit quaternion xyzw.
        :param joints: (q1, q2) [rad].
        :return: the three moving transforms.
        """
        return [Transform(p, c, tuple(b[:3]), tuple(b[3:]))
                for (p, c), b in zip(self.moving_frames, self.moving(position, orientation,
                                                                     joints))]
