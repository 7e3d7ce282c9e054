"""The rotor mixer's speeds (``uam_core.plant.Mixer.rotor_speeds``) compiled.

The reference's scalar arithmetic in its order (``min``/``max`` as Python's builtins):
the same speeds bit for bit (tests/test_kernels.py). The wrench of the speeds stays
numpy's product with the mixer matrix (a BLAS call whose order of sums is its own).
"""

from __future__ import annotations

import math

import numpy as np

from . import jit


@jit
def _clamp(x, lo, hi):
    x = lo if lo > x else x  # min(max(x, lo), hi) as Python's builtins
    return hi if hi < x else x


@jit
def _fit(base, part, lo, hi):
    # plant._fit
    s = 1.0
    for i in range(4):
        b, c = base[i], part[i]
        if c > 0.0 and b + c > hi:
            r = (hi - b) / c
            s = r if r < s else s
        elif c < 0.0 and b + c < lo:
            r = (lo - b) / c
            s = r if r < s else s
    return 0.0 if 0.0 > s else s


@jit
def rotor_speeds(A_inv, lo, hi, U1, U2, U3, U4):
    """Return the rotor speeds [rad/s] of wrench U1..U4 within [lo, hi] (squared speeds).

    :param A_inv: the inverse of the mixer matrix (4, 4).
    :param lo: the lowest squared speed [rad^2/s^2]; ``hi`` the highest.
    :param U1: the thrust [N]; ``U2``..``U4`` the torques [N m].
    :return: the four speeds, a new array.
    """
    out = np.empty(4)
    inside = True
    for i in range(4):
        w2 = A_inv[i, 0] * U1 + A_inv[i, 1] * U2 + A_inv[i, 2] * U3 + A_inv[i, 3] * U4
        out[i] = w2
        if not (lo <= w2 <= hi):
            inside = False
    if inside:  # within reach: the wrench as asked
        for i in range(4):
            out[i] = math.sqrt(out[i])
        return out
    b0 = _clamp(A_inv[0, 0] * U1, lo, hi)
    base, tilt, yaw = np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        base[i] = b0
        tilt[i] = A_inv[i, 1] * U2 + A_inv[i, 2] * U3
    s_tilt = _fit(base, tilt, lo, hi)
    for i in range(4):
        base[i] = base[i] + s_tilt * tilt[i]
        yaw[i] = A_inv[i, 3] * U4
    s_yaw = _fit(base, yaw, lo, hi)
    for i in range(4):
        out[i] = math.sqrt(_clamp(base[i] + s_yaw * A_inv[i, 3] * U4, lo, hi))
    return out
