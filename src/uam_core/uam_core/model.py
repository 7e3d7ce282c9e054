"""The immutable model of the aerial manipulator and its Pinocchio kinematic tree.

Following Pinocchio, a model is built once and never changed; each user (plant, CLIK,
controller) creates its own mutable ``pinocchio.Data`` workspace with :meth:`UamModel.data`.

The floating base is written as six one-axis joints, PX PY PZ RZ RY RX, so that Pinocchio's
generalized coordinates are exactly the paper's: ``[x y z psi theta phi q1 q2]`` with ZYX
Euler angles (R = Rz(psi) Ry(theta) Rx(phi), DESIGN.md section 5) and their time
derivatives as velocities. The five intermediate bodies are massless; the UAV body sits on
the RX joint, whose frame is the body frame. Then ABA gives the exact coupled dynamics and
the frame Jacobian's columns are J_zeta (x y z psi q1 q2) and J_beta (theta phi) of eq. 19.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

# Indices into the generalized coordinates q = [x y z psi theta phi q1 q2].
IX, IY, IZ, IPSI, ITHETA, IPHI, IQ1, IQ2 = range(8)
NQ = 8
ZETA = (IX, IY, IZ, IPSI, IQ1, IQ2)  # zeta = [xi, psi, q] (section II-D)
BETA = (ITHETA, IPHI)  # [theta, phi]


@dataclass(frozen=True)
class UavParams:
    mass: float
    inertia: tuple[float, float, float]
    rotor_arm_length: float
    thrust_coefficient: float
    drag_coefficient: float
    rotor_speed_min: float
    rotor_speed_max: float
    motor_time_constant: float


@dataclass(frozen=True)
class ArmParams:
    base_offset: tuple[float, float, float]
    joint1_axis: tuple[float, float, float]
    joint2_axis: tuple[float, float, float]
    link_direction: tuple[float, float, float]
    link_mass: float
    link_length: float
    link_inertia_joint: float
    link_inertia_axial: float


@dataclass(frozen=True)
class PhysicalParams:
    gravity: float
    uav: UavParams
    arm: ArmParams

    @classmethod
    def from_params(cls, p: dict) -> 'PhysicalParams':
        uav = UavParams(**{f: p[f'uav.{f}'] for f in UavParams.__dataclass_fields__})
        arm = ArmParams(**{f: p[f'arm.{f}'] for f in ArmParams.__dataclass_fields__})
        return cls(p['gravity'], uav, arm)


def _unit(v, name) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ValueError(f'{name}: axis must not be zero')
    return v / n


def _revolute(axis: np.ndarray):
    """Pinocchio joint for a unit axis: the fast RX/RY/RZ when aligned."""
    for i, cls in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        e = np.zeros(3)
        e[i] = 1.0
        if np.allclose(axis, e):
            return cls()
    return pin.JointModelRevoluteUnaligned(axis)


def _rod_inertia(mass, length, inertia_joint, inertia_axial, direction) -> pin.Inertia:
    """A link as a rod from its joint along `direction`: CoM at L/2 (DESIGN.md section 5)."""
    com = direction * (length / 2.0)
    i_com = inertia_joint - mass * (length / 2.0) ** 2  # parallel-axis theorem
    if i_com <= 0.0:
        raise ValueError('arm.link_inertia_joint: smaller than m (L/2)^2, not a physical link')
    # i_com about axes normal to the rod, inertia_axial about the rod.
    rot = np.eye(3) * i_com + np.outer(direction, direction) * (inertia_axial - i_com)
    return pin.Inertia(mass, com, rot)


class UamModel:
    """Quadrotor plus 2-DOF arm as one Pinocchio tree (immutable once built).

    ``payload_mass`` is a point mass at the end effector: the plant has it, the
    controllers' nominal model does not (the tip_mass scenario).
    """

    def __init__(self, phys: PhysicalParams, payload_mass: float = 0.0, lock_arm: bool = False,
                 uav_body: bool = True):
        # uav_body=False leaves the UAV body massless: the arm alone on a moving base, as
        # the paper plant's RNE coupling (eqs. 8-12) needs it.
        self.phys = phys
        self.payload_mass = float(payload_mass)
        uav, arm = phys.uav, phys.arm
        m = pin.Model()
        m.gravity = pin.Motion(np.array([0.0, 0.0, -phys.gravity]), np.zeros(3))
        parent = 0
        for cls, name in ((pin.JointModelPX, 'x'), (pin.JointModelPY, 'y'),
                          (pin.JointModelPZ, 'z'), (pin.JointModelRZ, 'psi'),
                          (pin.JointModelRY, 'theta'), (pin.JointModelRX, 'phi')):
            parent = m.addJoint(parent, cls(), pin.SE3.Identity(), name)
        self.body_joint = parent
        if uav_body:
            m.appendBodyToJoint(parent, pin.Inertia(uav.mass, np.zeros(3),
                                                    np.diag(uav.inertia)), pin.SE3.Identity())
        direction = _unit(arm.link_direction, 'arm.link_direction')
        link = _rod_inertia(arm.link_mass, arm.link_length, arm.link_inertia_joint,
                            arm.link_inertia_axial, direction)
        tip = pin.SE3(np.eye(3), direction * arm.link_length)
        base = pin.SE3(np.eye(3), np.asarray(arm.base_offset, dtype=float))
        if lock_arm:
            # The arm welded at q = 0: its links become part of the UAV body.
            m.appendBodyToJoint(parent, link, base)
            m.appendBodyToJoint(parent, link, base * tip)
            ee_joint, ee_place = parent, base * tip * tip
        else:
            j1 = m.addJoint(parent, _revolute(_unit(arm.joint1_axis, 'arm.joint1_axis')), base,
                            'q1')
            m.appendBodyToJoint(j1, link, pin.SE3.Identity())
            j2 = m.addJoint(j1, _revolute(_unit(arm.joint2_axis, 'arm.joint2_axis')), tip, 'q2')
            m.appendBodyToJoint(j2, link, pin.SE3.Identity())
            ee_joint, ee_place = j2, tip
        if self.payload_mass > 0.0:
            m.appendBodyToJoint(ee_joint, pin.Inertia(self.payload_mass, np.zeros(3),
                                                      np.zeros((3, 3))), ee_place)
        self.ee_frame = m.addFrame(pin.Frame('end_effector', ee_joint, 0, ee_place,
                                             pin.FrameType.OP_FRAME))
        self.pin = m
        self.nq = m.nq  # 8, or 6 with the arm locked
        self.total_mass = float(sum(i.mass for i in m.inertias))

    def data(self) -> pin.Data:
        """A fresh mutable workspace for this model."""
        return self.pin.createData()
