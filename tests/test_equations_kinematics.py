"""Tests of kinematics, angle conventions and signal frames against independent formulas.

Kinematics, angle conventions and the signals' frames, each against an independent
formulation at random states (eqs. 19-20, theta_e, the odometry twist).

The reference forward kinematics is written here by hand from the geometry of docs/design.md
section 5 (link 1 hangs along -z_B from the UAV's centre of mass, joint 1 about y_B,
joint 2 about x of link 1); it shares no code with Pinocchio's tree in model.py. Elementary
rotations are built from Rodrigues' formula, quaternions by Hamilton products.
"""

import math

import numpy as np
import pytest

from uam_core import kinematics
from uam_core import signals
from uam_core.model import BETA, ZETA, PhysicalParams, UamModel

RNG = np.random.default_rng(20261215)


def skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rodrigues(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    W = skew(a)
    return np.eye(3) + math.sin(angle) * W + (1.0 - math.cos(angle)) * W @ W


def rx(a):
    return rodrigues((1, 0, 0), a)


def ry(a):
    return rodrigues((0, 1, 0), a)


def rz(a):
    return rodrigues((0, 0, 1), a)


def vee(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def random_q(n=8, scale=0.6):
    q = RNG.uniform(-scale, scale, n)
    q[:3] = RNG.uniform(-2.0, 2.0, 3)
    q[3] = RNG.uniform(-math.pi, math.pi)
    return q


@pytest.fixture
def geom(load):
    p = load()
    # the closed form below is for the configured geometry: check it is the one of docs/design.md
    assert p['arm.joint1_axis'] == (0.0, 1.0, 0.0) and p['arm.joint2_axis'] == (1.0, 0.0, 0.0)
    assert p['arm.link_direction'] == (0.0, 0.0, -1.0)
    return p


@pytest.fixture
def kin(geom):
    return kinematics.Kinematics(UamModel(PhysicalParams.from_params(geom)))


def fk(p, q):
    """Return the end-effector position and rotation, by hand (eqs. 19-20).

    End-effector position and rotation, by hand: R_B = Rz(psi) Ry(theta) Rx(phi),
    p_T = xi + R_B (o + Ry(q1) L d + Ry(q1) Rx(q2) L d).
    """
    x, y, z, psi, theta, phi, q1, q2 = q
    RB = rz(psi) @ ry(theta) @ rx(phi)
    L = p['arm.link_length']
    d, o = np.array(p['arm.link_direction']), np.array(p['arm.base_offset'])
    R1 = RB @ ry(q1)
    R2 = R1 @ rx(q2)
    pos = np.array([x, y, z]) + RB @ o + R1 @ (L * d) + R2 @ (L * d)
    return pos, R2


def fk_jacobian(p, q, h=1e-6):
    """Return world velocities per unit rate of each coordinate, by central differences.

    World linear and angular velocity per unit rate of each coordinate, by central
    differences of the hand-written forward kinematics.
    """
    J = np.zeros((6, 8))
    _, R0 = fk(p, q)
    for i in range(8):
        dq = np.zeros(8)
        dq[i] = h
        p1, R1 = fk(p, q + dq)
        p2, R2 = fk(p, q - dq)
        J[:3, i] = (p1 - p2) / (2 * h)
        J[3:, i] = vee((R1 - R2) / (2 * h) @ R0.T)
    return J


def euler_of(R):
    """(phi, theta, psi) of R = Rz Ry Rx, by hand."""
    return (math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
            math.atan2(R[1, 0], R[0, 0]))


# --- rotations and Euler angles ------------------------------------------------------------

@pytest.mark.parametrize('trial', range(5))
def test_eq20_zyx_rotation_and_its_inverse(trial):
    phi, theta, psi = RNG.uniform(-1.4, 1.4, 3)
    R = kinematics.rot_zyx(phi, theta, psi)
    np.testing.assert_allclose(R, rz(psi) @ ry(theta) @ rx(phi), atol=1e-14)
    np.testing.assert_allclose(kinematics.euler_zyx(R), (phi, theta, psi), atol=1e-12)


@pytest.mark.parametrize('trial', range(5))
def test_eq20_T_is_the_papers_matrix_and_maps_euler_rates(trial):
    phi, theta, psi = RNG.uniform(-1.3, 1.3, 3)
    T = kinematics.euler_rate_matrix(phi, theta, psi)
    Sp, Cp, St, Ct = math.sin(psi), math.cos(psi), math.sin(theta), math.cos(theta)
    paper = np.array([[0.0, -Sp, Cp * Ct], [0.0, Cp, Sp * Ct], [1.0, 0.0, -St]])  # eq. 20
    np.testing.assert_allclose(T, paper, atol=1e-15)
    # world angular velocity from the time derivative of R along Euler rates
    rates = RNG.normal(size=3)  # phi_dot, theta_dot, psi_dot
    h = 1e-6
    eul = np.array([phi, theta, psi])
    R = kinematics.rot_zyx(*eul)
    Rdot = (kinematics.rot_zyx(*(eul + h * rates))
            - kinematics.rot_zyx(*(eul - h * rates))) / (2 * h)
    w_world = vee(Rdot @ R.T)
    np.testing.assert_allclose(T @ rates[::-1], w_world, atol=1e-8)
    # body rates are R^T w_world; the inverse map gives the Euler rates back
    wb = np.array(kinematics.body_rates_from_euler(phi, theta, psi, *rates))
    np.testing.assert_allclose(wb, vee(R.T @ Rdot), atol=1e-8)
    np.testing.assert_allclose(kinematics.euler_rates_from_body(phi, theta, wb), rates, atol=1e-10)


# --- forward kinematics, eq. 19 ------------------------------------------------------------

@pytest.mark.parametrize('trial', range(6))
def test_eq19_forward_kinematics_closed_form(kin, geom, trial):
    q = random_q()
    pos, R = fk(geom, q)
    p_pin, R_pin = kin.ee_pose(q)
    np.testing.assert_allclose(p_pin, pos, atol=1e-12)
    np.testing.assert_allclose(R_pin, R, atol=1e-12)
    kappa = kin.kappa(q)  # [x y z phi theta psi] of the end effector
    np.testing.assert_allclose(kappa[:3], pos, atol=1e-12)
    np.testing.assert_allclose(kappa[3:], euler_of(R), atol=1e-10)
    kappa2, R2, _, _ = kin.pose_and_jacobians(q)
    np.testing.assert_allclose(kappa2, kappa, atol=1e-12)
    np.testing.assert_allclose(R2, R, atol=1e-12)


@pytest.mark.parametrize('trial', range(6))
def test_eq19_J_zeta_and_J_beta_columns(kin, geom, trial):
    q = random_q()
    J = fk_jacobian(geom, q)
    Jz, Jb = kin.jacobians(q)
    np.testing.assert_allclose(Jz, J[:, list(ZETA)], atol=1e-8)  # x y z psi q1 q2
    np.testing.assert_allclose(Jb, J[:, list(BETA)], atol=1e-8)  # theta phi
    _, _, Jz2, Jb2 = kin.pose_and_jacobians(q)
    np.testing.assert_allclose(Jz2, Jz, atol=1e-14)
    np.testing.assert_allclose(Jb2, Jb, atol=1e-14)


@pytest.mark.parametrize('trial', range(6))
def test_eq19_kappa_dot_is_the_time_derivative_of_kappa(kin, geom, trial):
    q = random_q()
    dq = RNG.normal(size=8)
    h = 1e-6
    k1 = np.array([*fk(geom, q + h * dq)[0], *euler_of(fk(geom, q + h * dq)[1])])
    k0 = np.array([*fk(geom, q - h * dq)[0], *euler_of(fk(geom, q - h * dq)[1])])
    np.testing.assert_allclose(kinematics.kappa_dot(kin, q, dq), (k1 - k0) / (2 * h), atol=1e-6)


# --- theta_e -------------------------------------------------------------------------------

def _quat_of(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    cands = [t, R[0, 0], R[1, 1], R[2, 2]]
    i = int(np.argmax(cands))
    if i == 0:
        w = math.sqrt(1 + t) / 2
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                         (R[1, 0] - R[0, 1]) / (4 * w)])
    j, k = (i % 3) + 1, ((i + 1) % 3) + 1
    ii, jj, kk = i - 1, j - 1, k - 1
    s = math.sqrt(1 + R[ii, ii] - R[jj, jj] - R[kk, kk]) * 2
    out = np.zeros(4)
    out[0] = (R[kk, jj] - R[jj, kk]) / s
    out[i] = s / 4
    out[j] = (R[jj, ii] + R[ii, jj]) / s
    out[k] = (R[kk, ii] + R[ii, kk]) / s
    return out


@pytest.mark.parametrize('trial', range(8))
def test_theta_e_is_the_angle_between_actual_and_desired_orientation(trial):
    Ra = kinematics.rot_zyx(*RNG.uniform(-1.5, 1.5, 3))
    axis, angle = RNG.normal(size=3), RNG.uniform(0.0, math.pi)
    Rd = Ra @ rodrigues(axis, angle)  # desired = actual turned by `angle` about `axis`
    assert kinematics.rotation_error(Ra, Rd) == pytest.approx(angle, abs=1e-12)
    # another formulation: twice the angle between the two unit quaternions
    Rb = kinematics.rot_zyx(*RNG.uniform(-1.5, 1.5, 3))
    qa, qb = _quat_of(Ra), _quat_of(Rb)
    expected = 2.0 * math.acos(min(1.0, abs(float(qa @ qb))))
    assert kinematics.rotation_error(Ra, Rb) == pytest.approx(expected, abs=1e-7)


def test_wrap_angle_into_minus_pi_pi():
    for a in RNG.uniform(-20, 20, 50):
        w = kinematics.wrap_angle(a)
        assert -math.pi < w <= math.pi
        assert (a - w) / (2 * math.pi) == pytest.approx(round((a - w) / (2 * math.pi)), abs=1e-9)
    assert kinematics.wrap_angle(math.pi) == pytest.approx(math.pi)


# --- the signals as the messages carry them ------------------------------------------------

def qmul(a, b):
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def qrot(qt, v):
    """Rotate v by the (x, y, z, w) quaternion."""
    x, y, z, w = qt
    u = np.array([x, y, z])
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


@pytest.mark.parametrize('trial', range(6))
def test_odometry_orientation_is_Rz_Ry_Rx_as_a_quaternion(trial):
    phi, theta, psi = RNG.uniform(-1.4, 1.4, 3)

    def h(a, i):  # the quaternion (x, y, z, w) of a turn by a about axis i
        return tuple(math.sin(a / 2) if j == i else (math.cos(a / 2) if j == 3 else 0.0)
                     for j in range(4))
    expected = qmul(qmul(h(psi, 2), h(theta, 1)), h(phi, 0))
    np.testing.assert_allclose(signals.quat_from_euler(phi, theta, psi), expected, atol=1e-14)
    v = RNG.normal(size=3)
    np.testing.assert_allclose(qrot(expected, v), kinematics.rot_zyx(phi, theta, psi) @ v,
                               atol=1e-12)
    np.testing.assert_allclose(signals.euler_from_quat(*expected), (phi, theta, psi), atol=1e-12)
    # yaw alone, as the base reference carries it
    z, w = signals.yaw_quat(psi)
    assert (z, w) == pytest.approx(h(psi, 2)[2:], abs=1e-15)
    assert signals.yaw_from_quat(z, w) == pytest.approx(psi, abs=1e-14)
    assert signals.yaw_from_quat(-z, -w) == pytest.approx(psi, abs=1e-14)  # the same rotation


@pytest.mark.parametrize('trial', range(6))
def test_odometry_twist_is_in_the_body_frame(trial):
    """nav_msgs/Odometry: twist in child_frame_id (the body).

    Linear: R^T xi_dot; angular:
    the body rates, vee(R^T R_dot), with R_dot by a finite difference along the rates.
    """
    q = random_q()
    v = RNG.normal(size=8)
    x, y, z, psi, theta, phi = q[:6]
    dpsi, dtheta, dphi = v[3:6]
    R = kinematics.rot_zyx(phi, theta, psi)
    h = 1e-6
    Rdot = (kinematics.rot_zyx(phi + h * dphi, theta + h * dtheta, psi + h * dpsi)
            - kinematics.rot_zyx(phi - h * dphi, theta - h * dtheta, psi - h * dpsi)) / (2 * h)
    odom, joints = signals.encode_state(q, v, (0.3, -0.4))
    np.testing.assert_allclose(odom.position, q[:3], atol=0)
    np.testing.assert_allclose(odom.linear, R.T @ v[:3], atol=1e-12)
    np.testing.assert_allclose(odom.angular, vee(R.T @ Rdot), atol=1e-8)
    np.testing.assert_allclose(qrot(odom.orientation, np.eye(3)[0]), R[:, 0], atol=1e-12)
    assert joints.position == tuple(q[6:8]) and joints.velocity == tuple(v[6:8])
    assert joints.effort == (0.3, -0.4)
    # a subscriber decodes the world velocity and the Euler rates (q8/v8 order)
    m = signals.decode_state(1.5, odom, joints)
    assert m.t == 1.5
    np.testing.assert_allclose(m.velocity, v[:3], atol=1e-12)
    np.testing.assert_allclose(m.euler, (phi, theta, psi), atol=1e-12)
    np.testing.assert_allclose(m.euler_rate, (dphi, dtheta, dpsi), atol=1e-10)
    np.testing.assert_allclose(m.q8(), q, atol=1e-12)
    np.testing.assert_allclose(m.v8(), v, atol=1e-10)


def test_decode_reads_a_foreign_body_frame_twist():
    """A twist not written by our encoder: yawed by 90 degrees, body x moves along world y.

    A twist written by someone else (not our encoder): a UAV yawed by 90 degrees moving
    forward along its body x moves along world y.
    """
    odom = signals.Odometry((0.0, 0.0, 1.0),
                            (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)),
                            (2.0, 0.0, 0.0), (0.0, 0.0, 0.5))
    m = signals.decode_state(0.0, odom, signals.Joints((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
    np.testing.assert_allclose(m.velocity, (0.0, 2.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(m.euler, (0.0, 0.0, math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(m.euler_rate, (0.0, 0.0, 0.5), atol=1e-12)
    # pitched up by 0.3 rad and rolling at 1 rad/s about body x
    th = 0.3
    odom = signals.Odometry((0.0, 0.0, 1.0), (0.0, math.sin(th / 2), 0.0, math.cos(th / 2)),
                            (1.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    m = signals.decode_state(0.0, odom, signals.Joints((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
    np.testing.assert_allclose(m.velocity, (math.cos(th), 0.0, -math.sin(th)), atol=1e-12)
    # omega_world = R x = (cos th, 0, -sin th) = T [psi_dot theta_dot phi_dot] at psi = 0
    np.testing.assert_allclose(m.euler_rate, (1.0, 0.0, 0.0), atol=1e-12)


def test_references_on_the_wire_keep_yaw_and_rates():
    zeta = np.array([0.1, 0.2, 1.0, 2.9, 0.3, -0.2])
    ref = signals.References(0.5, zeta, np.arange(6.0), -np.arange(6.0), np.ones(6)).wire()
    assert ref.t == 0.5 and ref.zeta == pytest.approx(tuple(zeta), abs=1e-15)
    assert ref.zeta_dot == tuple(np.arange(6.0)) and ref.zeta_ddot == tuple(-np.arange(6.0))
