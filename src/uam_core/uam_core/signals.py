"""The signals exchanged between blocks, in exactly the form the ROS messages carry them.

Plant -> odometry (position, quaternion, body-frame twist, as nav_msgs/Odometry) and joint
states; CLIK -> references (a yaw as a quaternion, as in MultiDOFJointTrajectory);
controllers -> wrench and joint efforts. Batch mode passes every signal through the same
encode/decode functions as the nodes do, so a lockstep graph run and a batch run compute
with bit-identical inputs (DESIGN.md section 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import body_rates_from_euler, euler_rates_from_body, rot_zyx


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (sf * ct * cp - cf * st * sp, cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp, cf * ct * cp + sf * st * sp)


def euler_from_quat(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """(phi, theta, psi) of a unit quaternion, ZYX."""
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


@dataclass(frozen=True)
class Odometry:
    """nav_msgs/Odometry of the UAV base: world pose, twist in the body frame."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # x, y, z, w
    linear: tuple[float, float, float]  # body frame (child_frame_id)
    angular: tuple[float, float, float]  # body frame


@dataclass(frozen=True)
class Joints:
    """sensor_msgs/JointState of the arm."""

    position: tuple[float, float]
    velocity: tuple[float, float]
    effort: tuple[float, float]


def encode_state(q: np.ndarray, v: np.ndarray, effort=(0.0, 0.0)) -> tuple[Odometry, Joints]:
    """Plant generalized coordinates/velocities -> the messages' fields."""
    phi, theta, psi = float(q[5]), float(q[4]), float(q[3])
    R = rot_zyx(phi, theta, psi)
    vb = R.T @ v[0:3]
    wb = body_rates_from_euler(phi, theta, psi, float(v[5]), float(v[4]), float(v[3]))
    odom = Odometry((float(q[0]), float(q[1]), float(q[2])), quat_from_euler(phi, theta, psi),
                    (float(vb[0]), float(vb[1]), float(vb[2])), wb)
    joints = Joints((float(q[6]), float(q[7])), (float(v[6]), float(v[7])),
                    (float(effort[0]), float(effort[1])))
    return odom, joints


@dataclass
class Measurement:
    """What a controller knows at t_k, decoded from odometry and joint states."""

    t: float
    position: np.ndarray  # xi, world
    velocity: np.ndarray  # xi_dot, world
    euler: tuple[float, float, float]  # phi, theta, psi
    euler_rate: tuple[float, float, float]  # phi_dot, theta_dot, psi_dot
    q: np.ndarray  # joints
    dq: np.ndarray

    def q8(self) -> np.ndarray:
        """Generalized coordinates [x y z psi theta phi q1 q2]."""
        phi, theta, psi = self.euler
        return np.array([*self.position, psi, theta, phi, *self.q])

    def v8(self) -> np.ndarray:
        dphi, dtheta, dpsi = self.euler_rate
        return np.array([*self.velocity, dpsi, dtheta, dphi, *self.dq])


def decode_state(t: float, odom: Odometry, joints: Joints) -> Measurement:
    phi, theta, psi = euler_from_quat(*odom.orientation)
    R = rot_zyx(phi, theta, psi)
    vel = R @ np.array(odom.linear)
    rates = euler_rates_from_body(phi, theta, odom.angular)
    return Measurement(t, np.array(odom.position), vel, (phi, theta, psi), rates,
                       np.array(joints.position), np.array(joints.velocity))


@dataclass
class References:
    """CLIK output at t_k: zeta_r = [x y z psi q1 q2] and its derivatives, and kappa_d."""

    t: float
    zeta: np.ndarray
    zeta_dot: np.ndarray
    zeta_ddot: np.ndarray
    kappa_d: np.ndarray  # [x y z phi theta psi] desired end-effector pose

    def wire(self) -> 'References':
        """The same references after the trip through the messages (yaw as a quaternion)."""
        zeta = self.zeta.copy()
        zeta[3] = yaw_from_quat(*yaw_quat(float(zeta[3])))
        return References(self.t, zeta, self.zeta_dot.copy(), self.zeta_ddot.copy(),
                          self.kappa_d.copy())


def yaw_quat(psi: float) -> tuple[float, float]:
    """(z, w) of a rotation about z (x = y = 0)."""
    return math.sin(psi / 2.0), math.cos(psi / 2.0)


def yaw_from_quat(z: float, w: float) -> float:
    return 2.0 * math.atan2(z, w) if w >= 0.0 else 2.0 * math.atan2(-z, -w)


@dataclass
class Commands:
    """Controller outputs: body wrench U1..U4 and joint torques Gamma."""

    wrench: np.ndarray
    effort: np.ndarray
