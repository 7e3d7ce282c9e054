"""The signals exchanged between blocks, in exactly the form the ROS messages carry them.

Plant -> odometry (position, quaternion, body-frame twist, as nav_msgs/Odometry) and joint
states; CLIK -> references (a yaw as a quaternion, as in MultiDOFJointTrajectory);
controllers -> wrench and joint efforts. Batch mode passes every signal through the same
encode/decode functions as the nodes do, so a lockstep graph run and a batch run compute
with bit-identical inputs (docs/design.md section 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import body_rates_from_euler, euler_rates_from_body


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Return the quaternion (x, y, z, w) of R = Rz(psi) Ry(theta) Rx(phi), angles [rad].

    :param phi: roll [rad].
    :param theta: pitch [rad].
    :param psi: yaw [rad].
    :return: (x, y, z, w).
    """
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (sf * ct * cp - cf * st * sp, cf * st * cp + sf * ct * sp,
            cf * ct * sp - sf * st * cp, cf * ct * cp + sf * st * sp)


def euler_from_quat(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """Return the ZYX angles (phi, theta, psi) [rad] of a unit quaternion (x, y, z, w).

    :param x: the quaternion's x.
    :param y: its y.
    :param z: its z.
    :param w: its w.
    :return: (phi, theta, psi) [rad].
    """
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    theta = math.atan2(s, math.sqrt(1.0 - s * s))  # asin loses precision near +-pi/2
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
    """Plant generalized coordinates/velocities -> the messages' fields.

    Written with scalar math (not numpy): it runs at every tick of every run.

    :param q: the generalized coordinates (8,) [m, rad].
    :param v: the generalized velocities (8,) [m/s, rad/s].
    :param effort: the joint torques (q1, q2) [N m].
    :return: (the odometry, the joint state), as the messages carry them.
    """
    x, y, z, psi, theta, phi, q1, q2 = q.tolist()
    vx, vy, vz, dpsi, dtheta, dphi, dq1, dq2 = v.tolist()
    R = _rot_rows(phi, theta, psi)
    # body-frame linear velocity R^T v (rows of R^T are the columns of R)
    vb = (R[0][0] * vx + R[1][0] * vy + R[2][0] * vz,
          R[0][1] * vx + R[1][1] * vy + R[2][1] * vz,
          R[0][2] * vx + R[1][2] * vy + R[2][2] * vz)
    wb = body_rates_from_euler(phi, theta, psi, dphi, dtheta, dpsi)
    odom = Odometry((x, y, z), quat_from_euler(phi, theta, psi), vb, wb)
    joints = Joints((q1, q2), (dq1, dq2), (float(effort[0]), float(effort[1])))
    return odom, joints


def _rot_rows(phi, theta, psi):
    """Rz(psi) Ry(theta) Rx(phi) as nested tuples (see kinematics.rot_zyx)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
            (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
            (-st, ct * sf, ct * cf))


@dataclass
class Measurement:
    """What a controller knows at t_k, decoded from odometry and joint states."""

    t: float
    position: tuple[float, float, float]  # xi, world
    velocity: tuple[float, float, float]  # xi_dot, world
    euler: tuple[float, float, float]  # phi, theta, psi
    euler_rate: tuple[float, float, float]  # phi_dot, theta_dot, psi_dot
    q: tuple[float, float]  # joints
    dq: tuple[float, float]

    def q8(self) -> np.ndarray:
        """Generalized coordinates [x y z psi theta phi q1 q2].

        :return: the coordinates (8,) [m, rad].
        """
        phi, theta, psi = self.euler
        return np.array([*self.position, psi, theta, phi, *self.q])

    def v8(self) -> np.ndarray:
        """Generalized velocities [m/s, rad/s] in the order of q8().

        :return: the velocities (8,) [m/s, rad/s].
        """
        dphi, dtheta, dpsi = self.euler_rate
        return np.array([*self.velocity, dpsi, dtheta, dphi, *self.dq])


def decode_state(t: float, odom: Odometry, joints: Joints) -> Measurement:
    """Return the Measurement at ``t`` [s] that the odometry and joint state carry.

    :param t: the time stamp [s].
    :param odom: pose [m] and body-frame twist [m/s, rad/s].
    :param joints: joint angles [rad] and rates [rad/s].
    :return: the measurement.
    """
    phi, theta, psi = euler_from_quat(*odom.orientation)
    R = _rot_rows(phi, theta, psi)
    bx, by, bz = odom.linear
    vel = (R[0][0] * bx + R[0][1] * by + R[0][2] * bz,
           R[1][0] * bx + R[1][1] * by + R[1][2] * bz,
           R[2][0] * bx + R[2][1] * by + R[2][2] * bz)
    rates = euler_rates_from_body(phi, theta, odom.angular)
    return Measurement(t, odom.position, vel, (phi, theta, psi), rates, joints.position,
                       joints.velocity)


@dataclass
class References:
    """CLIK output at t_k: zeta_r = [x y z psi q1 q2] and its derivatives, and kappa_d."""

    t: float
    zeta: np.ndarray
    zeta_dot: np.ndarray
    zeta_ddot: np.ndarray
    kappa_d: np.ndarray  # [x y z phi theta psi] desired end-effector pose

    def wire(self) -> 'References':
        """The same references after the trip through the messages (yaw as a quaternion).

        Tuples, as the message fields are: controllers index them at every tick.

        :return: the references as a subscriber decodes them.
        """
        zeta = self.zeta.tolist()
        zeta[3] = yaw_from_quat(*yaw_quat(zeta[3]))
        return References(self.t, tuple(zeta), tuple(self.zeta_dot.tolist()),
                          tuple(self.zeta_ddot.tolist()), self.kappa_d)


def yaw_quat(psi: float) -> tuple[float, float]:
    """Return (z, w) of the quaternion of a rotation by ``psi`` [rad] about z (x = y = 0).

    :param psi: the yaw [rad].
    :return: (z, w).
    """
    return math.sin(psi / 2.0), math.cos(psi / 2.0)


def yaw_from_quat(z: float, w: float) -> float:
    """Return the yaw [rad] in (-pi, pi] of a rotation about z given as (z, w).

    :param z: the quaternion's z.
    :param w: its w.
    :return: the yaw [rad].
    """
    return 2.0 * math.atan2(z, w) if w >= 0.0 else 2.0 * math.atan2(-z, -w)
