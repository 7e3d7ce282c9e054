"""Kinematics (eqs. 19-20) against finite differences; angle conversions; theta_e."""

import math

import numpy as np
import pytest

from uam_core import kinematics
from uam_core.model import BETA, ZETA, PhysicalParams, UamModel
from uam_core.signals import decode_state, encode_state, euler_from_quat, quat_from_euler


@pytest.fixture
def kin(load):
    return kinematics.Kinematics(UamModel(PhysicalParams.from_params(load())))


CONFIGS = [np.array([0.1, -0.2, 1.0, 0.3, 0.05, -0.04, 0.2, -0.3]),
           np.array([1.0, 2.0, 3.0, -2.0, -0.3, 0.25, -0.7, 0.6]),
           np.zeros(8)]


@pytest.mark.parametrize('q', CONFIGS)
def test_jacobians_match_finite_differences_of_the_pose(kin, q):
    """J_zeta, J_beta map coordinate rates to the end effector's world twist."""
    p0, R0 = kin.ee_pose(q)
    Jz, Jb = kin.jacobians(q)
    J = np.zeros((6, 8))
    J[:, list(ZETA)] = Jz
    J[:, list(BETA)] = Jb
    h = 1e-6
    for i in range(8):
        dq = np.zeros(8)
        dq[i] = h
        p1, R1 = kin.ee_pose(q + dq)
        p2, R2 = kin.ee_pose(q - dq)
        v = (p1 - p2) / (2 * h)
        W = (R1 - R2) / (2 * h) @ R0.T  # skew(omega)
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(J[:3, i], v, atol=1e-8)
        np.testing.assert_allclose(J[3:, i], w, atol=1e-8)


@pytest.mark.parametrize('q', CONFIGS)
def test_eq19_kappa_dot_matches_finite_difference(kin, q):
    rng = np.random.default_rng(1)
    dq = rng.normal(size=8)
    h = 1e-6
    fd = (kin.kappa(q + h * dq) - kin.kappa(q - h * dq)) / (2 * h)
    np.testing.assert_allclose(kinematics.kappa_dot(kin, q, dq), fd, atol=1e-6)


def test_eq20_T_maps_euler_rates_to_angular_velocity():
    eul = np.array([0.3, -0.4, 1.1])  # phi theta psi
    rates = np.array([0.2, -0.5, 0.7])
    h = 1e-6
    R = kinematics.rot_zyx(*eul)
    W = (kinematics.rot_zyx(*(eul + h * rates))
         - kinematics.rot_zyx(*(eul - h * rates))) / (2 * h) @ R.T
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    T = kinematics.euler_rate_matrix(*eul)
    np.testing.assert_allclose(T @ rates[::-1], w, atol=1e-8)
    wb = kinematics.body_rates_from_euler(*eul, *rates)
    np.testing.assert_allclose(R @ np.array(wb), w, atol=1e-8)
    np.testing.assert_allclose(kinematics.euler_rates_from_body(eul[0], eul[1], wb), rates,
                               atol=1e-12)


def test_at_hover_end_effector_rotation_is_Rz_psi_Ry_q1_Rx_q2(kin):
    """docs/design.md section 5: the arm geometry makes J_zeta well conditioned at hover."""
    q = np.array([0, 0, 1.0, 0.4, 0, 0, 0.3, -0.2])
    _, R = kin.ee_pose(q)
    np.testing.assert_allclose(R, kinematics.rot_zyx(-0.2, 0.3, 0.4), atol=1e-12)
    Jz, _ = kin.jacobians(q)
    assert np.linalg.cond(Jz) < 20


def test_rotation_error_is_precise_near_zero_and_never_nan():
    R = kinematics.rot_zyx(0.1, 0.2, 0.3)
    assert kinematics.rotation_error(R, R) == 0.0
    for angle in (1e-9, 1e-6, 0.5, math.pi - 1e-9):
        Rd = R @ kinematics.rot_zyx(angle, 0.0, 0.0)
        assert kinematics.rotation_error(R, Rd) == pytest.approx(angle, rel=1e-6)
    # arccos would give NaN for a trace rounded above 3
    assert not math.isnan(kinematics.rotation_error(np.eye(3) * (1 + 1e-15), np.eye(3)))


def test_quaternion_and_state_encoding_round_trip():
    eul = (0.2, -0.3, 2.5)
    np.testing.assert_allclose(euler_from_quat(*quat_from_euler(*eul)), eul, atol=1e-12)
    q = np.array([0.1, 0.2, 1.3, 2.5, -0.3, 0.2, 0.4, -0.5])
    v = np.array([0.3, -0.1, 0.2, 0.05, -0.2, 0.3, 1.0, -2.0])
    odom, joints = encode_state(q, v)
    # the encoding itself, independently of the decoder: body-frame twist (R^T v, and the
    # body rates as R^T of the world angular velocity T(eta) [psi_dot theta_dot phi_dot])
    R = kinematics.rot_zyx(q[5], q[4], q[3])
    np.testing.assert_allclose(odom.linear, R.T @ v[:3], atol=1e-12)
    w_world = kinematics.euler_rate_matrix(q[5], q[4], q[3]) @ v[3:6]
    np.testing.assert_allclose(odom.angular, R.T @ w_world, atol=1e-12)
    x, y, z, w = odom.orientation
    assert w > 0 and math.hypot(x, y, z, w) == pytest.approx(1.0)
    Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(Rq, R, atol=1e-12)
    m = decode_state(0.0, odom, joints)
    np.testing.assert_allclose(m.q8(), q, atol=1e-12)
    np.testing.assert_allclose(m.v8(), v, atol=1e-12)
