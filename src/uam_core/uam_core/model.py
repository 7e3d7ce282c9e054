"""The immutable model of the aerial manipulator and its Pinocchio kinematic tree.

Following Pinocchio, a model is built once and never changed; each user (plant, CLIK,
controller) creates its own mutable ``pinocchio.Data`` workspace with :meth:`UamModel.data`.

The floating base is written as six one-axis joints, PX PY PZ RZ RY RX, so that Pinocchio's
generalized coordinates are exactly the paper's: ``[x y z psi theta phi q1 q2]`` with ZYX
Euler angles (R = Rz(psi) Ry(theta) Rx(phi), docs/design.md section 5) and their time
derivatives as velocities. The five intermediate bodies are massless; the UAV body sits on
the RX joint, whose frame is the body frame. Then ABA gives the exact coupled dynamics and
the frame Jacobian's columns are J_zeta (x y z psi q1 q2) and J_beta (theta phi) of eq. 19.

The tree above the base is the robot description (uam_core.urdf, generated from
config/uam.yaml): Pinocchio's URDF parser builds it on the six base joints. The same tree
written joint by joint (``source='hand'``, the model before the URDF) is kept: the two give
the same inertias, placements, mass matrix and ABA, number for number (tests/test_urdf.py).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import urdf
# The parameter types, also imported from here (they were defined here before physical.py).
from .physical import ArmParams, PhysicalParams, UavParams  # noqa: F401

# Indices into the generalized coordinates q = [x y z psi theta phi q1 q2].
IX, IY, IZ, IPSI, ITHETA, IPHI, IQ1, IQ2 = range(8)
NQ = 8
ZETA = (IX, IY, IZ, IPSI, IQ1, IQ2)  # zeta = [xi, psi, q] (section II-D)
BETA = (ITHETA, IPHI)  # [theta, phi]


def _revolute(axis: np.ndarray):
    """Pinocchio joint for a unit axis: the fast RX/RY/RZ when aligned."""
    for i, cls in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        e = np.zeros(3)
        e[i] = 1.0
        if np.allclose(axis, e):
            return cls()
    return pin.JointModelRevoluteUnaligned(axis)


def _rod_inertia(mass, length, inertia_joint, inertia_axial, direction) -> pin.Inertia:
    """A link as a rod from its joint along `direction`: CoM at L/2 (docs/design.md section 5)."""
    com, rot = urdf.rod_inertia(mass, length, inertia_joint, inertia_axial, direction)
    return pin.Inertia(mass, com, rot)


# The six one-axis joints of the floating base, in the order of q.
_BASE_JOINTS = ((pin.JointModelPX, 'x'), (pin.JointModelPY, 'y'), (pin.JointModelPZ, 'z'),
                (pin.JointModelRZ, 'psi'), (pin.JointModelRY, 'theta'), (pin.JointModelRX, 'phi'))
SOURCES = ('urdf', 'hand')


def _base(m: pin.Model, joints) -> int:
    parent = 0
    for cls, name in joints:
        parent = m.addJoint(parent, cls(), pin.SE3.Identity(), name)
    return parent


def _hand_built(phys: PhysicalParams, lock_arm: bool, uav_body: bool):
    """The tree written joint by joint (the model before the URDF; kept for comparison)."""
    uav, arm = phys.uav, phys.arm
    m = pin.Model()
    parent = _base(m, _BASE_JOINTS)
    if uav_body:
        m.appendBodyToJoint(parent, pin.Inertia(uav.mass, np.zeros(3),
                                                np.diag(uav.inertia)), pin.SE3.Identity())
    direction = urdf.unit(arm.link_direction, 'arm.link_direction')
    link = _rod_inertia(arm.link_mass, arm.link_length, arm.link_inertia_joint,
                        arm.link_inertia_axial, direction)
    tip = pin.SE3(np.eye(3), direction * arm.link_length)
    base = pin.SE3(np.eye(3), np.asarray(arm.base_offset, dtype=float))
    if lock_arm:
        # The arm welded at q = 0: its links become part of the UAV body.
        m.appendBodyToJoint(parent, link, base)
        m.appendBodyToJoint(parent, link, base * tip)
        return m, parent, parent, base * tip * tip
    j1 = m.addJoint(parent, _revolute(urdf.unit(arm.joint1_axis, 'arm.joint1_axis')), base,
                    'q1')
    m.appendBodyToJoint(j1, link, pin.SE3.Identity())
    j2 = m.addJoint(j1, _revolute(urdf.unit(arm.joint2_axis, 'arm.joint2_axis')), tip, 'q2')
    m.appendBodyToJoint(j2, link, pin.SE3.Identity())
    return m, parent, j2, tip


def _from_urdf(phys: PhysicalParams, lock_arm: bool, uav_body: bool):
    """The tree of the robot description (uam_core.urdf) on the six-joint base.

    Pinocchio parses the URDF with base_link on an RX root joint named phi; that model
    is appended to the five joints PX PY PZ RZ RY, so q is the paper's [x y z psi theta
    phi q1 q2]. A locked arm is Pinocchio's reduced model at q1 = q2 = 0.
    """
    xml = urdf.robot_description(phys, uav_inertial=uav_body)
    cls, name = _BASE_JOINTS[-1]
    tree = pin.buildModelFromXML(xml, cls(), name)
    five = pin.Model()
    frame = five.addJointFrame(_base(five, _BASE_JOINTS[:-1]))
    m = pin.appendModel(five, tree, frame, pin.SE3.Identity())
    if lock_arm:
        m = pin.buildReducedModel(m, [m.getJointId(j) for j in urdf.JOINTS], np.zeros(m.nq))
    ee = m.frames[m.getFrameId(urdf.END_EFFECTOR)]
    return m, m.getJointId(name), ee.parentJoint, ee.placement


class UamModel:
    """Quadrotor plus 2-DOF arm as one Pinocchio tree (immutable once built).

    ``payload_mass`` is a point mass at the end effector: the plant has it, the
    controllers' nominal model does not (the tip_mass scenario). ``uav_body=False``
    leaves the UAV body massless: the arm alone on a moving base, as the paper plant's
    RNE coupling (eqs. 8-12) needs it. ``source`` is 'urdf' (built by Pinocchio's URDF
    parser from uam_core.urdf's robot description) or 'hand' (written joint by joint, as
    before the URDF); tests/test_urdf.py checks that the two are the same model.
    Raises ValueError for an unknown source or unphysical geometry (naming the key).

    :param phys: the vehicle's physical parameters.
    :param payload_mass: a point mass at the end effector [kg].
    :param lock_arm: the arm's joints left out (held at zero).
    :param uav_body: False: the UAV body massless.
    :param source: 'urdf' or 'hand'.
    :raises ValueError: for an unknown source or unphysical geometry (naming the key).
    """

    def __init__(self, phys: PhysicalParams, payload_mass: float = 0.0, lock_arm: bool = False,
                 uav_body: bool = True, source: str = 'urdf'):
        if source not in SOURCES:
            raise ValueError(f'model source {source!r}: expected one of {", ".join(SOURCES)}')
        self.phys = phys
        self.payload_mass = float(payload_mass)
        self.source = source
        build = _from_urdf if source == 'urdf' else _hand_built
        m, self.body_joint, ee_joint, ee_place = build(phys, lock_arm, uav_body)
        m.gravity = pin.Motion(np.array([0.0, 0.0, -phys.gravity]), np.zeros(3))
        if self.payload_mass > 0.0:
            m.appendBodyToJoint(ee_joint, pin.Inertia(self.payload_mass, np.zeros(3),
                                                      np.zeros((3, 3))), ee_place)
        if source == 'urdf':
            self.ee_frame = m.getFrameId(urdf.END_EFFECTOR)
        else:
            self.ee_frame = m.addFrame(pin.Frame(urdf.END_EFFECTOR, ee_joint, 0, ee_place,
                                                 pin.FrameType.OP_FRAME))
        self.pin = m
        self.nq = m.nq  # 8, or 6 with the arm locked
        self.total_mass = float(sum(i.mass for i in m.inertias))

    def data(self) -> pin.Data:
        """A fresh mutable workspace for this model.

        :return: a new ``pinocchio.Data`` of this model.
        """
        return self.pin.createData()
