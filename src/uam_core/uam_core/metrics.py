"""Tracking metrics of section IV: end-effector errors, RMSE, Figs. 10 and 11.

* position error: Euclidean distance between desired and actual end-effector positions;
* rotation error theta_e: angle of R_T^T R_d (kinematics.rotation_error, NaN-free);
* RMSE of both over the run;
* normalised RMSE (Fig. 10): each controller's RMSE divided by the largest RMSE among the
  controllers compared in the same scenario, so the worst is 1;
* force and torque variation (Fig. 11): the total variation sum |u_k+1 - u_k| of each
  input (U1 force, U2..U4 torques, joint torques), normalised the same way.
"""

from __future__ import annotations

import math

import numpy as np

# (theta_e: uam_core.kinematics.rot_zyx and rotation_error, all samples at once)

INPUT_NAMES = ('U1', 'U2', 'U3', 'U4', 'tau1', 'tau2')


def tracking_errors(p_des, eul_des, p_act, R_act) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample position error [m] and rotation error [rad].

    :param p_des: the desired positions (N, 3) [m].
    :param eul_des: the desired [phi theta psi] rows (N, 3) [rad].
    :param p_act: the actual positions (N, 3) [m].
    :param R_act: the actual rotation matrices (N, 3, 3).
    :return: (e_pos (N,) [m], e_rot (N,) [rad]).
    """
    e_pos = np.linalg.norm(np.asarray(p_des) - np.asarray(p_act), axis=1)
    eul = np.asarray(eul_des, dtype=float).reshape(-1, 3)
    R = np.asarray(R_act, dtype=float).reshape(-1, 3, 3)
    # rot_zyx and rotation_error (uam_core.kinematics) for all samples at once
    cf, sf = np.cos(eul[:, 0]), np.sin(eul[:, 0])
    ct, st = np.cos(eul[:, 1]), np.sin(eul[:, 1])
    cp, sp = np.cos(eul[:, 2]), np.sin(eul[:, 2])
    Rd = np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
                   sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
                   -st, ct * sf, ct * cf], axis=1).reshape(-1, 3, 3)
    E = np.einsum('nki,nkj->nij', R, Rd)  # R_actual^T R_desired
    s = 0.5 * np.sqrt((E[:, 2, 1] - E[:, 1, 2]) ** 2 + (E[:, 0, 2] - E[:, 2, 0]) ** 2
                      + (E[:, 1, 0] - E[:, 0, 1]) ** 2)
    c = 0.5 * (E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2] - 1.0)
    return e_pos, np.arctan2(s, c)


def rmse(x) -> float:
    """Return the root mean square of ``x`` (NaN for no samples).

    :param x: the samples (any shape).
    :return: the RMS (NaN for no samples).
    """
    x = np.asarray(x, dtype=float)
    return math.sqrt(float(np.mean(x * x))) if x.size else float('nan')


def total_variation(u) -> np.ndarray:
    """Return the sum over time of |u_k+1 - u_k| of ``u`` (n, m), per column (m,).

    :param u: the signal (n, m), one row per sample.
    :return: the total variation of each column (m,).
    """
    u = np.asarray(u, dtype=float)
    return np.abs(np.diff(u, axis=0)).sum(axis=0) if len(u) > 1 else np.zeros(u.shape[1:])


def summary(e_pos, e_rot, inputs) -> dict:
    """Return the metrics of one run as plain floats.

    :param e_pos: the position errors [m] (n,).
    :param e_rot: the rotation errors [rad] (n,).
    :param inputs: the control inputs (n, 6): U1..U4 [N, N m], tau_q1, tau_q2 [N m].
    :return: {'pos_rmse' [m], 'rot_rmse' [rad], 'pos_max' [m], 'rot_max' [rad],
        'variation': {input name: its total variation}}.
    """
    tv = total_variation(inputs)
    return {'pos_rmse': rmse(e_pos), 'rot_rmse': rmse(e_rot),
            'pos_max': float(np.max(e_pos)) if len(e_pos) else float('nan'),
            'rot_max': float(np.max(e_rot)) if len(e_rot) else float('nan'),
            'variation': {n: float(v) for n, v in zip(INPUT_NAMES, tv)}}


def normalise(values: dict) -> dict:
    """{name: x} -> {name: x / max(x)} (Figs. 10-11); zeros stay zero.

    :param values: {name: a non-negative number}.
    :return: {name: x / max(x)} (all zeros if the largest is zero).
    """
    top = max(values.values()) if values else 0.0
    return {k: (v / top if top > 0 else 0.0) for k, v in values.items()}
