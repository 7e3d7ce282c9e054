"""The RK4 bookkeeping of ``uam_core.plant.Plant.step`` as compiled kernels.

The reference (plant.py) writes the step on the state x = [q, v] with k_i = f(x_i) =
[v_i, a_i]. Here the same arithmetic, element by element in the same order, runs on a
scratch array K (4, 2n) that holds k1..k4, so that the plant only calls ABA four times
and these kernels four times a step. Without fast-math each element is computed by the
same IEEE operations as numpy's, so the state is the reference's bit for bit
(tests/test_kernels.py).
"""

from __future__ import annotations

import math

from . import jit


@jit
def stage(x, K, i, a, c, qs, vs):
    """Store k_i = [v_i, a] and write the next stage's state [qs, vs] = x + c k_i.

    :param x: the state at the step's start [q, v] (2n,).
    :param K: the scratch array (4, 2n); row i gets k_i.
    :param i: the stage 0..3; v_i is x's velocity for i = 0, else the previous ``vs``.
    :param a: the accelerations a_i = ABA at the stage's state (n,).
    :param c: the stage's step [s] (h/2, h/2, h; unused after the last stage).
    :param qs: the next stage's coordinates (n,), overwritten.
    :param vs: its velocities (n,), overwritten.
    """
    n = a.shape[0]
    for j in range(n):
        K[i, j] = x[n + j] if i == 0 else vs[j]
        K[i, n + j] = a[j]
    for j in range(n):  # (two arrays of their own: Pinocchio takes them faster than views)
        qs[j] = x[j] + c * K[i, j]
        vs[j] = x[n + j] + c * K[i, n + j]


@jit
def finish(x, K, h6, out) -> bool:
    """Write out = x + (h/6) (k1 + 2 (k2 + k3) + k4); return whether it is all finite.

    :param x: the state at the step's start (2n,).
    :param K: k1..k4 (4, 2n).
    :param h6: h / 6 [s].
    :param out: the state at the step's end (2n,), overwritten.
    :return: True if ``out`` is all finite.
    """
    ok = True
    for j in range(x.shape[0]):
        s = K[0, j] + 2.0 * (K[1, j] + K[2, j])
        out[j] = x[j] + h6 * (s + K[3, j])
        if not math.isfinite(out[j]):
            ok = False
    return ok
