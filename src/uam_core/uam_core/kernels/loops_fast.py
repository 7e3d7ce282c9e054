"""The controllers' per-tick scalar code compiled: inner loops, eqs. 22-33, the arm's loops.

One call a block a tick: :func:`quad_step` is ``QuadController.step`` (the outer x/y PID
of eqs. 23-24, U1 of eq. 28, the thrust filter, eq. 22, the attitude-reference filters,
the four inner loops and the gyroscopic terms of eqs. 31-33); :func:`joint_loops` is the
scalar part of ``ComputedTorque.step`` (the q1, q2 loops of eq. 37 and the coordinates
RNEA takes; Pinocchio's RNEA stays in Python). An inner loop is :func:`loop_step`: the
explicit or implicit adaptive super-twisting of ``super_twisting.py``, the law of
``implicit_stw.py`` or the PID of ``pid.py``.

The readable classes in uam_core.control are the reference. They keep their state and
gains in the float arrays laid out below (properties over them), so that a block's
kernel and its Python objects read and write the same numbers: diagnostics(),
set_params() and configure() work on either. Every operation here is the reference's in
its order (``max``/``min`` as Python's builtins, which keep the first of equal values),
without fast-math, so the compiled blocks give the reference's numbers bit for bit over
whole runs (tests/test_kernels.py). Everything these kernels call is in this file:
numba's cache tracks a kernel's own source file only.
"""

from __future__ import annotations

import math

from . import jit

# One loop's state (an array of LOOP_STATE floats; the outer x/y PIDs use the same form).
SIGMA, K1, K2, V, SIGMA_DOT, DIFF_STARTED, DIFF_Z, INTEGRAL = range(8)
LOOP_STATE = 8
# One loop's parameters (LOOP_PARAMS floats).
(LAW, PERIOD, LAM, ALPHA, EPSILON, FLOOR, CEILING, IMPLICIT, DIFF_A, FEEDFORWARD, KP, KI,
 KD, HORIZON, K1_MIN, K1_MAX, RATE, BAND, IMPL_EPSILON, BETA_0) = range(20)
LOOP_PARAMS = 20
#: LAW's codes.
LAW_PID, LAW_STWCA, LAW_IMPLICIT_STW = 0.0, 1.0, 2.0

# The quadrotor controller's own parameters and state.
(Q_MASS, Q_GRAVITY, Q_IXX, Q_IYY, Q_IZZ, Q_MODEL_BASED, Q_PERIOD, Q_U1_TAU, Q_U1_A,
 Q_D1_PHI_A, Q_D1_THETA_A, Q_D2_PHI_A, Q_D2_THETA_A) = range(13)
QUAD_PARAMS = 13
# (each filter: [started, value])
Q_U1, Q_D1_PHI, Q_D1_THETA, Q_D2_PHI, Q_D2_THETA = 0, 2, 4, 6, 8
Q_PHI_D, Q_THETA_D = 10, 11
QUAD_STATE = 12
#: The rows of the quadrotor controller's loop arrays: z, roll, pitch, yaw, outer x, y.
QUAD_ROWS = 6
#: quad_step's input: euler, euler_rate, position, velocity, zeta_r, its two derivatives.
QUAD_INPUT = 30
#: joint_loops' input: q, dq, zeta_r[4:6], zeta_r_dot[4:6], zeta_r_ddot[4:6], euler.
ARM_INPUT = 13


@jit
def filtered_derivative(F, a, h, x):
    """Return dx/dt of control.filters.FilteredDerivative on a float, its state in F.

    :param F: the filter's state [started, z] (2,), updated.
    :param a: its 1 - exp(-h / tau).
    :param h: the period [s].
    :param x: the sample.
    :return: the derivative's estimate.
    """
    if F[0] == 0.0:
        F[0] = 1.0
        F[1] = x * 1.0
        return 0.0 * x
    step = a * (x - F[1])
    F[1] = F[1] + step
    return step / h


@jit
def _implicit_step(sigma, v, k1, k2, h):
    # super_twisting.implicit_step
    target = sigma + h * v
    band = h * h * k2
    if abs(target) <= band:
        s_next = 0.0
        sgn = target / band if band > 0.0 else 0.0
    else:
        b = h * k1
        r = 0.5 * (-b + math.sqrt(b * b + 4.0 * (abs(target) - band)))
        sgn = 1.0 if target > 0.0 else (-1.0 if target < 0.0 else 0.0)
        s_next = sgn * r * r
    return (s_next - sigma) / h, sgn


@jit
def pid_step(P, S, e, e_rate):
    """Pid.__call__: return kp e + ki int(e) + kd e_rate, then integrate e.

    :param P: the loop's parameters (LOOP_PARAMS).
    :param S: its state (LOOP_STATE), the integral advanced.
    :param e: the error.
    :param e_rate: the error rate to differentiate.
    :return: u.
    """
    u = P[KP] * e + P[KI] * S[INTEGRAL] + P[KD] * e_rate
    S[INTEGRAL] += e * P[PERIOD]
    return u


@jit
def loop_step(P, S, e, e_dot, a_ref):
    """InnerLoop.__call__: return the commanded acceleration, advance the loop's state.

    One function, not one per law: numba's compile time grows with the functions.

    :param P: the loop's parameters (LOOP_PARAMS).
    :param S: its state (LOOP_STATE), advanced.
    :param e: the error [m or rad].
    :param e_dot: its rate [m/s or rad/s].
    :param a_ref: the reference acceleration [m/s^2 or rad/s^2].
    :return: the commanded acceleration [m/s^2 or rad/s^2].
    """
    law = P[LAW]
    if law == LAW_PID:
        S[SIGMA] = e_dot
        return (a_ref if P[FEEDFORWARD] != 0.0 else 0.0) - pid_step(P, S, e, e_dot)
    lam, h = P[LAM], P[PERIOD]
    sigma = e_dot + lam * e  # eq. 25
    S[SIGMA] = sigma
    k1, k2, v = S[K1], S[K2], S[V]
    if law == LAW_STWCA:  # super_twisting.AdaptiveSuperTwisting.__call__
        sigma_dot = filtered_derivative(S[DIFF_STARTED:DIFF_Z + 1], P[DIFF_A], h, sigma)
        S[SIGMA_DOT] = sigma_dot
        s = 1.0 if sigma > 0.0 else (-1.0 if sigma < 0.0 else 0.0)
        if P[IMPLICIT] != 0.0:
            u, s = _implicit_step(sigma, v, k1, k2, h)
        else:
            u = -k1 * math.sqrt(abs(sigma)) * s + v  # eq. 30
        v -= h * k2 * s
        alpha, eps = P[ALPHA], P[EPSILON]
        if abs(sigma) > eps:  # eqs. 38-40
            k1 += h * alpha / (abs(sigma_dot) + eps)
            k2 += h * alpha / (2.0 * math.sqrt(abs(sigma)))
        else:
            k1 -= h * k1
            k2 -= h * k2
        # max(k, floor), min(k, ceiling) as Python's builtins (the first of equals)
        floor, ceiling = P[FLOOR], P[CEILING]
        if floor > 0.0:
            k1 = floor if floor > k1 else k1
            k2 = floor if floor > k2 else k2
        if ceiling > 0.0:
            k1 = ceiling if ceiling < k1 else k1
            k2 = ceiling if ceiling < k2 else k2
    elif law == LAW_IMPLICIT_STW:  # implicit_stw.ImplicitAdaptiveSuperTwisting.__call__
        horizon = P[HORIZON]
        horizon = 2.0 * h if 2.0 * h > horizon else horizon  # max(horizon, 2 h)
        du, sgn = _implicit_step(sigma, 0.0, k1, k2, horizon)
        u = v + du
        v -= h * k2 * sgn
        grow = 1.0 if abs(sigma) > P[BAND] else -1.0
        k1 += h * P[RATE] * grow
        k1 = P[K1_MIN] if P[K1_MIN] > k1 else k1  # min(max(k1, k1_min), k1_max)
        k1 = P[K1_MAX] if P[K1_MAX] < k1 else k1
        eps = P[IMPL_EPSILON]
        k2 = 2.0 * eps * k1 + P[BETA_0] + 4.0 * eps ** 2  # ImplicitStwGains.k2
    else:  # a law code with no branch here: NaN, which the plant refuses (never silent)
        return math.nan
    S[K1], S[K2], S[V] = k1, k2, v
    return a_ref - lam * e_dot + u


@jit
def quad_step(QP, QS, LP, LS, inp, out):
    """QuadController.step: write U1..U4 into ``out`` (4,) and advance every state.

    :param QP: the controller's parameters (QUAD_PARAMS).
    :param QS: its state (QUAD_STATE), advanced.
    :param LP: the loops' parameters (QUAD_ROWS, LOOP_PARAMS).
    :param LS: their states (QUAD_ROWS, LOOP_STATE), advanced.
    :param inp: the measurement and references (QUAD_INPUT) [m, rad, s].
    :param out: U1..U4 [N, N m], overwritten.
    """
    phi, theta, psi = inp[0], inp[1], inp[2]
    dphi, dtheta, dpsi = inp[3], inp[4], inp[5]
    x, y, z = inp[6], inp[7], inp[8]
    vx, vy, vz = inp[9], inp[10], inp[11]
    m, g, h = QP[Q_MASS], QP[Q_GRAVITY], QP[Q_PERIOD]
    az = loop_step(LP[0], LS[0], z - inp[14], vz - inp[20], inp[26])  # eq. 28
    U1 = m * (az + g) / (math.cos(theta) * math.cos(phi))
    v_phi = pid_step(LP[4], LS[4], inp[12] - x, -vx)  # eqs. 23-24
    v_theta = pid_step(LP[5], LS[5], inp[13] - y, -vy)
    u1 = U1  # the thrust filter (LowPass)
    if QP[Q_U1_TAU] > 0.0:
        if QS[Q_U1] == 0.0:
            QS[Q_U1] = 1.0
            QS[Q_U1 + 1] = U1 * 1.0
        else:
            QS[Q_U1 + 1] = QS[Q_U1 + 1] + QP[Q_U1_A] * (U1 - QS[Q_U1 + 1])
        u1 = QS[Q_U1 + 1]
    least = 1e-6 * m * g
    k = m / (least if least > u1 else u1)  # eq. 22 (max as Python's)
    sp, cp = math.sin(psi), math.cos(psi)
    phi_d = k * (sp * v_phi - cp * v_theta)
    theta_d = k * (cp * v_phi + sp * v_theta)
    QS[Q_PHI_D], QS[Q_THETA_D] = phi_d, theta_d
    dphi_d = filtered_derivative(QS[Q_D1_PHI:Q_D1_PHI + 2], QP[Q_D1_PHI_A], h, phi_d)
    dtheta_d = filtered_derivative(QS[Q_D1_THETA:Q_D1_THETA + 2], QP[Q_D1_THETA_A], h, theta_d)
    ddphi_d = filtered_derivative(QS[Q_D2_PHI:Q_D2_PHI + 2], QP[Q_D2_PHI_A], h, dphi_d)
    ddtheta_d = filtered_derivative(QS[Q_D2_THETA:Q_D2_THETA + 2], QP[Q_D2_THETA_A], h, dtheta_d)
    Ixx, Iyy, Izz = QP[Q_IXX], QP[Q_IYY], QP[Q_IZZ]
    a_phi = loop_step(LP[1], LS[1], phi - phi_d, dphi - dphi_d, ddphi_d)
    a_theta = loop_step(LP[2], LS[2], theta - theta_d, dtheta - dtheta_d, ddtheta_d)
    e_psi = psi - inp[15]
    e_psi = math.atan2(math.sin(e_psi), math.cos(e_psi))  # kinematics.wrap_angle
    a_psi = loop_step(LP[3], LS[3], e_psi, dpsi - inp[21], inp[27])
    U2, U3, U4 = Ixx * a_phi, Iyy * a_theta, Izz * a_psi
    if QP[Q_MODEL_BASED] != 0.0:
        U2 -= (Iyy - Izz) * dtheta * dpsi  # eqs. 31-33
        U3 -= (Izz - Ixx) * dphi * dpsi
        U4 -= (Ixx - Iyy) * dtheta * dphi
    out[0], out[1], out[2], out[3] = U1, U2, U3, U4


@jit
def joint_loops(LP, LS, inp, q, v, a):
    """ComputedTorque.step's scalar part: nu of eq. 36 and RNEA's q, v, a.

    :param LP: the q1, q2 loops' parameters (2, LOOP_PARAMS).
    :param LS: their states (2, LOOP_STATE), advanced.
    :param inp: the measurement and references (ARM_INPUT) [rad, rad/s, rad/s^2].
    :param q: RNEA's coordinates (8,), entries 3..7 overwritten.
    :param v: its velocities (8,), entries 6, 7 overwritten.
    :param a: its accelerations (8,), entries 6, 7 overwritten.
    """
    for i in range(2):
        # sigma_qi = q_dot_i - q_dot_ri + lambda_i (q_i - q_ri)  (eq. 37)
        a[6 + i] = loop_step(LP[i], LS[i], inp[i] - inp[4 + i], inp[2 + i] - inp[6 + i],
                             inp[8 + i])
        q[6 + i] = inp[i]
        v[6 + i] = inp[2 + i]
    q[3], q[4], q[5] = inp[12], inp[11], inp[10]
