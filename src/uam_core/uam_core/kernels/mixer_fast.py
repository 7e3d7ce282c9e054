"""The rotor mixer's speeds (``uam_core.plant.Mixer.rotor_speeds``) compiled.

The reference's scalar arithmetic in its order (``min``/``max`` as Python's builtins):
the same speeds bit for bit (tests/test_kernels.py). The wrench of the speeds stays
numpy's product with the mixer matrix (a BLAS call whose order of sums is its own).
"""

from __future__ import annotations

import math

from . import jit


@jit
def rotor_speeds(A_inv, lo, hi, U1, U2, U3, U4, out):
    """Write the rotor speeds [rad/s] of wrench U1..U4 within [lo, hi] into ``out``.

    One function without allocations (numba's compile time grows with both): the
    reference's lists are recomputed where they are read, the same operations each time.

    :param A_inv: the inverse of the mixer matrix (4, 4).
    :param lo: the lowest squared speed [rad^2/s^2].
    :param hi: the highest squared speed [rad^2/s^2].
    :param U1: the thrust [N].
    :param U2: the roll torque [N m].
    :param U3: the pitch torque [N m].
    :param U4: the yaw torque [N m].
    :param out: the four speeds (4,), overwritten.
    """
    inside = True
    for i in range(4):
        w2 = A_inv[i, 0] * U1 + A_inv[i, 1] * U2 + A_inv[i, 2] * U3 + A_inv[i, 3] * U4
        out[i] = w2
        if not (lo <= w2 <= hi):
            inside = False
    if inside:  # within reach: the wrench as asked
        for i in range(4):
            out[i] = math.sqrt(out[i])
        return
    # min(max(x, lo), hi) and min(s, r) as Python's builtins (the first of equals)
    b0 = A_inv[0, 0] * U1
    b0 = lo if lo > b0 else b0
    b0 = hi if hi < b0 else b0
    s_tilt = 1.0  # plant._fit of the tilt part on the collective
    for i in range(4):
        c = A_inv[i, 1] * U2 + A_inv[i, 2] * U3
        if c > 0.0 and b0 + c > hi:
            r = (hi - b0) / c
            s_tilt = r if r < s_tilt else s_tilt
        elif c < 0.0 and b0 + c < lo:
            r = (lo - b0) / c
            s_tilt = r if r < s_tilt else s_tilt
    s_tilt = 0.0 if 0.0 > s_tilt else s_tilt
    s_yaw = 1.0  # _fit of the yaw part on what is left
    for i in range(4):
        b = b0 + s_tilt * (A_inv[i, 1] * U2 + A_inv[i, 2] * U3)
        c = A_inv[i, 3] * U4
        if c > 0.0 and b + c > hi:
            r = (hi - b) / c
            s_yaw = r if r < s_yaw else s_yaw
        elif c < 0.0 and b + c < lo:
            r = (lo - b) / c
            s_yaw = r if r < s_yaw else s_yaw
    s_yaw = 0.0 if 0.0 > s_yaw else s_yaw
    for i in range(4):
        w2 = b0 + s_tilt * (A_inv[i, 1] * U2 + A_inv[i, 2] * U3) + s_yaw * A_inv[i, 3] * U4
        w2 = lo if lo > w2 else w2
        out[i] = math.sqrt(hi if hi < w2 else w2)
