"""The CLIK's rate of eq. 21 (``uam_core.clik.Clik``, reference ``Clik._rate``) compiled.

From the frame Jacobian J (6 x 8, LOCAL_WORLD_ALIGNED) and the pose of the end effector at
q_r = [zeta_r, theta, phi], the kernel forms kappa_r (eq. 19), the wrapped error e, the
twist T(eta_T,r) (kappa_d_dot + K e), b = twist - J_beta [theta_dot phi_dot], and solves
(J_zeta J_zeta^T + mu^2 I) y = b by Cholesky, zeta_r_dot = J_zeta^T y: the reference's
arithmetic, with the products and the factorisation written out.

Which reference. Against ``Clik._rate`` (numpy matmul and LAPACK's dposv, which order their
sums differently) the kernel agrees to rounding, about 1e-16 relative at each evaluation
(tests/test_kernels.py checks 1e-12 at many configurations). Over a whole run that is not
enough: the explicit super-twisting loops switch on the sign of sigma, so a last-bit
difference at one tick grows (30 s of the nominal helix with STWCA: 3e-3 N in the commanded
wrench). So the kernel is written as plain Python on floats and arrays, scalar operations
only (no BLAS, no ``math.hypot``, whose CPython and libm versions differ in the last bit):
run by CPython (``clik_rate.py_func``) it is the readable reference, and compiled it gives
the same numbers bit for bit, over whole runs (tests/test_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from . import jit
from ..model import BETA, ZETA

_ZETA = np.array(ZETA, dtype=np.int64)
_BETA = np.array(BETA, dtype=np.int64)


@jit
def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@jit
def clik_rate(J, R, pos, kd, kd_dot, K, mu2, rates, zeta, beta, e, zeta_dot) -> int:
    """Write e and zeta_r_dot of eq. 21; return 0, or k + 1 if pivot k is not positive.

    :param J: the end effector's frame Jacobian at q_r (6, 8), world-aligned.
    :param R: its rotation matrix (3, 3).
    :param pos: its position (3,) [m].
    :param kd: kappa_d (6,) [m, rad].
    :param kd_dot: its rate (6,) [m/s, rad/s].
    :param K: the CLIK gain (6,) [1/s].
    :param mu2: the damping squared.
    :param rates: [theta_dot, phi_dot] (2,) [rad/s], filtered as the reference does.
    :param zeta: J's columns of zeta (6,).
    :param beta: those of [theta, phi] (2,).
    :param e: the error kappa_d - kappa_r (6,), angles wrapped, overwritten.
    :param zeta_dot: zeta_r_dot (6,) [m/s, rad/s], overwritten.
    :return: 0, or k + 1 if pivot k of the damped solve is not positive.
    """
    phi = math.atan2(R[2, 1], R[2, 2])
    # sqrt of the sum, not math.hypot: CPython's hypot and libm's differ in the last bit
    theta = math.atan2(-R[2, 0], math.sqrt(R[2, 1] * R[2, 1] + R[2, 2] * R[2, 2]))
    psi = math.atan2(R[1, 0], R[0, 0])
    for i in range(3):
        e[i] = kd[i] - pos[i]
    e[3] = _wrap(kd[3] - phi)
    e[4] = _wrap(kd[4] - theta)
    e[5] = _wrap(kd[5] - psi)
    w = np.empty(6)
    for i in range(6):
        w[i] = kd_dot[i] + K[i] * e[i]
    # T of eq. 20 times the Euler rates in the order psi, theta, phi (kappa: phi theta psi)
    cp, sp = math.cos(psi), math.sin(psi)
    ct, st = math.cos(theta), math.sin(theta)
    b = np.empty(6)
    b[0], b[1], b[2] = w[0], w[1], w[2]
    b[3] = -sp * w[4] + cp * ct * w[3]
    b[4] = cp * w[4] + sp * ct * w[3]
    b[5] = w[5] - st * w[3]
    for i in range(6):
        b[i] -= J[i, beta[0]] * rates[0] + J[i, beta[1]] * rates[1]
    # A = J_zeta J_zeta^T + mu^2 I, lower triangle, factorised in place: A = L L^T
    A = np.empty((6, 6))
    for i in range(6):
        for j in range(i + 1):
            s = 0.0
            for c in range(6):
                s += J[i, zeta[c]] * J[j, zeta[c]]
            A[i, j] = s + mu2 if i == j else s
    for j in range(6):
        d = A[j, j]
        for c in range(j):
            d -= A[j, c] * A[j, c]
        if not d > 0.0:
            return j + 1
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, 6):
            s = A[i, j]
            for c in range(j):
                s -= A[i, c] * A[j, c]
            A[i, j] = s / d
    y = b  # forward then backward substitution, in place
    for i in range(6):
        s = y[i]
        for c in range(i):
            s -= A[i, c] * y[c]
        y[i] = s / A[i, i]
    for i in range(5, -1, -1):
        s = y[i]
        for c in range(i + 1, 6):
            s -= A[c, i] * y[c]
        y[i] = s / A[i, i]
    for j in range(6):
        s = 0.0
        for i in range(6):
            s += J[i, zeta[j]] * y[i]
        zeta_dot[j] = s
    return 0


class ClikRate:
    """Eq. 21's e and zeta_r_dot at q_r: Pinocchio's Jacobian, then :func:`clik_rate`.

    :param kin: the CLIK's ``uam_core.kinematics.Kinematics`` (its model and workspace).
    """

    def __init__(self, kin):
        self.m, self.d, self.frame = kin.model.pin, kin._data, kin.model.ee_frame
        # Compile the kernel (or load it from the cache) now, with the argument types of the
        # ticks, not at the first tick: in real-time mode that tick must not wait for it.
        z6 = np.zeros(6)
        self(np.zeros(8), z6, z6, z6, 1.0, np.zeros(2))

    def __call__(self, q8, kappa_d, kappa_d_dot, K, mu2, rates):
        """Return (e, zeta_r_dot) (6,) each; see :func:`clik_rate` for the arguments.

        :raises numpy.linalg.LinAlgError: as the reference, when the damped system is not
            positive definite.
        """
        m, d, frame = self.m, self.d, self.frame
        J = pin.computeFrameJacobian(m, d, q8, frame, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(m, d, frame)
        oMf = d.oMf[frame]
        e, zeta_dot = np.empty(6), np.empty(6)
        info = clik_rate(J, oMf.rotation, oMf.translation, kappa_d, kappa_d_dot, K, mu2,
                         rates, _ZETA, _BETA, e, zeta_dot)
        if info != 0:
            raise np.linalg.LinAlgError(f'CLIK: damped least squares failed (info {info})')
        return e, zeta_dot
