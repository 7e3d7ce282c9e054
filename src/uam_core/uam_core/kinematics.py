"""Forward kinematics of the end effector: kappa, J_zeta, J_beta and T(eta_T) (eqs. 19-20).

kappa = [x_T y_T z_T phi_T theta_T psi_T] (the paper's order); zeta = [x y z psi q1 q2].
Eq. 19 reads  kappa_dot = T(eta_T)^-1 [J_zeta zeta_dot + J_beta [theta_dot phi_dot]^T]
where J_zeta, J_beta map to the end effector's world linear and angular velocity and T
(block diag(I, T) on the linear part) turns Euler rates into angular velocity.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .model import BETA, ZETA, UamModel


def rot_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Return R = Rz(psi) Ry(theta) Rx(phi) (3x3) of ZYX Euler angles [rad].

    :param phi: roll [rad].
    :param theta: pitch [rad].
    :param psi: yaw [rad].
    :return: the rotation matrix (3, 3).
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
                     [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
                     [-st, ct * sf, ct * cf]])


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(phi, theta, psi) of R = Rz(psi) Ry(theta) Rx(phi); theta in [-pi/2, pi/2].

    :param R: a rotation matrix (3, 3).
    :return: (phi, theta, psi) [rad].
    """
    (r00, _, _), (r10, _, _), (r20, r21, r22) = R.tolist()
    return math.atan2(r21, r22), math.atan2(-r20, math.hypot(r21, r22)), math.atan2(r10, r00)


def euler_rate_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """T(eta) of eq. 20: world angular velocity = T @ [psi_dot, theta_dot, phi_dot].

    Its columns are z_W, Rz(psi) y and Rz(psi) Ry(theta) x, the ZYX rotation axes, so it
    multiplies the Euler rates in the order psi, theta, phi (phi does not enter).

    :param phi: roll [rad] (unused: it does not enter).
    :param theta: pitch [rad].
    :param psi: yaw [rad].
    :return: T (3, 3).
    """
    cp, sp = math.cos(psi), math.sin(psi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[0.0, -sp, cp * ct],
                     [0.0, cp, sp * ct],
                     [1.0, 0.0, -st]])


def body_rates_from_euler(phi, theta, psi, dphi, dtheta, dpsi) -> tuple[float, float, float]:
    """Return the body angular velocity omega_B [rad/s] of ZYX angles [rad] and rates [rad/s].

    :param phi: roll [rad].
    :param theta: pitch [rad].
    :param psi: yaw [rad].
    :param dphi: roll rate [rad/s].
    :param dtheta: pitch rate [rad/s].
    :param dpsi: yaw rate [rad/s].
    :return: omega_B (p, q, r) [rad/s], body frame.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (dphi - dpsi * st, dtheta * cf + dpsi * ct * sf, -dtheta * sf + dpsi * ct * cf)


def euler_rates_from_body(phi, theta, omega) -> tuple[float, float, float]:
    """Return (phi_dot, theta_dot, psi_dot) [rad/s] of angles [rad] and omega_B [rad/s].

    :param phi: roll [rad].
    :param theta: pitch [rad].
    :param omega: the body angular velocity (p, q, r) [rad/s].
    :return: (phi_dot, theta_dot, psi_dot) [rad/s].
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    p, q, r = omega
    return (p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct)


class Kinematics:
    """End-effector kinematics on a model, with its own Pinocchio workspace.

    :param model: the model (its own ``pinocchio.Data`` is made here).
    """

    def __init__(self, model: UamModel):
        self.model = model
        self._data = model.data()
        self._zeta = np.array(ZETA)
        self._beta = np.array(BETA)

    def ee_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the end effector's position [m] and rotation matrix, world frame, at q.

        :param q: the generalized coordinates (8,) [m, rad].
        :return: (position (3,) [m], rotation matrix (3, 3)).
        """
        m, d = self.model.pin, self._data
        pin.forwardKinematics(m, d, q)  # and the one frame: framesForwardKinematics does all
        oMf = pin.updateFramePlacement(m, d, self.model.ee_frame)
        return oMf.translation.copy(), oMf.rotation.copy()

    def kappa(self, q: np.ndarray) -> np.ndarray:
        """Return kappa = [xi_T, phi_T, theta_T, psi_T] [m, rad] of the coordinates q.

        :param q: the generalized coordinates (8,) [m, rad].
        :return: kappa (6,) [m, rad].
        """
        p, R = self.ee_pose(q)
        return np.array([p[0], p[1], p[2], *euler_zyx(R)])

    def jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (J_zeta 6x6, J_beta 6x2) of eq. 19 at q [m, rad] (after the FK of q).

        :param q: the generalized coordinates (8,) [m, rad].
        :return: (J_zeta (6, 6), J_beta (6, 2)).
        """
        m, d = self.model.pin, self._data
        J = pin.computeFrameJacobian(m, d, q, self.model.ee_frame, pin.LOCAL_WORLD_ALIGNED)
        return J.take(self._zeta, axis=1), J.take(self._beta, axis=1)

    def pose_and_jacobians(self, q: np.ndarray):
        """Return kappa [m, rad], R_T, J_zeta and J_beta at q in one pass (with the FK).

        :param q: the generalized coordinates (8,) [m, rad].
        :return: (kappa (6,) [m, rad], R_T (3, 3), J_zeta (6, 6), J_beta (6, 2)).
        """
        m, d = self.model.pin, self._data
        J = pin.computeFrameJacobian(m, d, q, self.model.ee_frame, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(m, d, self.model.ee_frame)
        oMf = d.oMf[self.model.ee_frame]
        R = oMf.rotation
        kappa = np.concatenate((oMf.translation, euler_zyx(R)))
        return kappa, R, J.take(self._zeta, axis=1), J.take(self._beta, axis=1)


def kappa_dot(kin: Kinematics, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Eq. 19: kappa_dot from zeta_dot and [theta_dot, phi_dot].

    :param kin: the kinematics of the model.
    :param q: the generalized coordinates (8,) [m, rad].
    :param dq: their rates (8,) [m/s, rad/s].
    :return: kappa_dot (6,) [m/s, rad/s].
    """
    kappa, _, Jz, Jb = kin.pose_and_jacobians(q)
    twist = Jz @ dq[list(ZETA)] + Jb @ dq[list(BETA)]
    T = euler_rate_matrix(*kappa[3:6])
    rates_psi_theta_phi = np.linalg.solve(T, twist[3:])
    return np.concatenate((twist[:3], rates_psi_theta_phi[::-1]))


def wrap_angle(a: float) -> float:
    """Return the angle ``a`` [rad] wrapped into (-pi, pi].

    :param a: the angle [rad].
    :return: the same angle in (-pi, pi] [rad].
    """
    return math.atan2(math.sin(a), math.cos(a))


def rotation_error(R_actual: np.ndarray, R_desired: np.ndarray) -> float:
    """theta_e of section IV-A, the angle of R_T^T R_d, in [0, pi].

    arccos((tr - 1)/2) loses precision near zero and gives NaN when rounding pushes its
    argument past 1; atan2 of the sine (from the skew part) and cosine (from the trace)
    does neither.

    :param R_actual: the end effector's rotation matrix (3, 3).
    :param R_desired: the desired rotation matrix (3, 3).
    :return: theta_e [rad].
    """
    E = R_actual.T @ R_desired
    s = 0.5 * math.sqrt((E[2, 1] - E[1, 2]) ** 2 + (E[0, 2] - E[2, 0]) ** 2
                        + (E[1, 0] - E[0, 1]) ** 2)
    c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
    return math.atan2(s, c)
