"""Where the end-effector position error comes from: a first-order split by eq. 19.

The end effector's position is p(q) with q = [x y z psi theta phi q1 q2]; eq. 19 gives its
Jacobian (the linear rows of J_zeta and J_beta). The CLIK (eq. 21) turns the desired pose
into a reference configuration q_r = [x_r y_r z_r psi_r theta phi q1_r q2_r], built with
the *measured* roll and pitch (the CLIK takes them as they are and moves zeta_r to
compensate them). The error e = p_d - p(q) is then

    e = [p_d - p(q_r)]                         reference: what the CLIK's own configuration
                                               misses (its lag behind kappa_d)
      + J_xi (xi_r - xi)                       UAV position (J_xi = I: exact)
      + J_eta (eta_r - eta)                    UAV attitude (psi, theta, phi columns)
      + J_q (q_r - q)                          joint angles
      + residual                               second order in q_r - q

with every Jacobian taken at the actual configuration q. The residual is what the first
order leaves; it is computed, not assumed, so a large one shows at once.

Scalar summaries: the RMS of each part's length [m], and each part's share of the mean
squared error, mean(e . part) / mean(|e|^2). The shares of the four parts and the residual
add up to 1 exactly (the parts and the residual add up to e at every sample).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .kinematics import Kinematics

PARTS = ('uav_position', 'uav_attitude', 'joints', 'reference')
# Columns of q (and of the Jacobian) that each tracking part takes.
_COLUMNS = {'uav_position': slice(0, 3), 'uav_attitude': slice(3, 6), 'joints': slice(6, 8)}


def reference_configuration(q: np.ndarray, zeta_r: np.ndarray) -> np.ndarray:
    """The configuration the CLIK's references describe, sample by sample.

    :param q: (N x 8) the measured [x y z psi theta phi q1 q2] [m, rad].
    :param zeta_r: (N x 6) the CLIK's [x_r y_r z_r psi_r q1_r q2_r] of the same ticks [m, rad].
    :return: (N x 8) zeta_r with the measured theta, phi (as eq. 21 uses them).
    :raises ValueError: if the shapes do not match.
    """
    q, zeta_r = np.atleast_2d(q), np.atleast_2d(zeta_r)
    if q.shape[1:] != (8,) or zeta_r.shape != (len(q), 6):
        raise ValueError(f'expected q N x 8 and zeta_r N x 6, got {q.shape} and {zeta_r.shape}')
    q_ref = np.empty_like(q, dtype=float)
    q_ref[:, 0:4] = zeta_r[:, 0:4]
    q_ref[:, 4:6] = q[:, 4:6]
    q_ref[:, 6:8] = zeta_r[:, 4:6]
    return q_ref


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def split_position_error(kin: Kinematics, q: np.ndarray, q_ref: np.ndarray,
                         p_des: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample parts of the end-effector position error p_d - p(q).

    :param kin: the kinematics of the model the run flew (its arm geometry).
    :param q: (N x 8) the actual configuration [m, rad].
    :param q_ref: (N x 8) the reference configuration (for a run: :func:`reference_configuration`)
        [m, rad].
    :param p_des: (N x 3) the desired end-effector position [m].
    :return: {part: N x 3 [m]} for each of PARTS, plus 'total' (p_d - p(q)) and 'residual' (total
        minus the sum of the parts). Angle differences are wrapped to (-pi, pi].
    :raises ValueError: if the shapes do not match.
    """
    q, q_ref, p_des = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, q_ref, p_des))
    n = len(q)
    if q.shape != (n, 8) or q_ref.shape != (n, 8) or p_des.shape != (n, 3):
        raise ValueError(f'expected q, q_ref N x 8 and p_des N x 3, got {q.shape}, '
                         f'{q_ref.shape} and {p_des.shape}')
    dq = q_ref - q
    dq[:, 3:6] = _wrap(dq[:, 3:6])
    out = {name: np.zeros((n, 3)) for name in (*PARTS, 'total', 'residual')}
    # Pinocchio's calls directly (Kinematics' own methods also convert to kappa): the
    # frame Jacobian's columns are those of q (model.py), its linear rows dp/dq.
    m, d, frame = kin.model.pin, kin.model.data(), kin.model.ee_frame
    lwa = pin.LOCAL_WORLD_ALIGNED
    for i in range(n):
        jac = pin.computeFrameJacobian(m, d, q[i], frame, lwa)[:3]
        pin.updateFramePlacement(m, d, frame)
        out['total'][i] = p_des[i] - d.oMf[frame].translation
        for name, cols in _COLUMNS.items():
            out[name][i] = jac[:, cols] @ dq[i, cols]
        pin.forwardKinematics(m, d, q_ref[i])
        pin.updateFramePlacement(m, d, frame)
        out['reference'][i] = p_des[i] - d.oMf[frame].translation
    out['residual'] = out['total'] - sum(out[name] for name in PARTS)
    return out


def summarise(parts: dict[str, np.ndarray]) -> dict:
    """Scalar figures of a split (from :func:`split_position_error`).

    :param parts: the split, {part: N x 3 [m]} (:func:`split_position_error`).
    :return: {'rms': {part: RMS of |part| [m]}, 'share': {part: mean(e . part) / mean(|e|^2)},
        'relative_residual': RMS |residual| / RMS |e|, 'samples': N, 'uav_position_rms': {'xy': RMS
        of its horizontal part, 'z': of its vertical part} [m]}; rms and share also hold 'total'
        and 'residual'. The shares of PARTS and 'residual' add up to 1. With no samples, or a zero
        error, the shares and the relative residual are NaN.
    """
    e = parts['total']
    n = len(e)
    mse = float(np.mean(np.sum(e * e, axis=1))) if n else 0.0
    rms, share = {}, {}
    for name in (*PARTS, 'residual', 'total'):
        x = parts[name]
        rms[name] = math.sqrt(float(np.mean(np.sum(x * x, axis=1)))) if n else math.nan
        share[name] = float(np.mean(np.sum(e * x, axis=1))) / mse if mse > 0 else math.nan
    rel = rms['residual'] / rms['total'] if n and rms['total'] > 0 else math.nan
    pos = parts['uav_position']
    axes = {'xy': math.sqrt(float(np.mean(np.sum(pos[:, :2] ** 2, axis=1)))) if n else math.nan,
            'z': math.sqrt(float(np.mean(pos[:, 2] ** 2))) if n else math.nan}
    return {'rms': rms, 'share': share, 'relative_residual': rel, 'samples': n,
            'uav_position_rms': axes}


def format_split(s: dict) -> str:
    """The split of one run as a small text table (what `uam analyze` prints).

    :param s: the figures of one split (:func:`summarise`).
    :return: the table, lines joined by newlines.
    """
    lines = ['  position error by source (first order, eq. 19)   RMS [m]   share of MSE']
    labels = {'uav_position': 'UAV position', 'uav_attitude': 'UAV attitude',
              'joints': 'joint angles', 'reference': 'CLIK reference', 'residual': 'residual',
              'total': 'total'}
    for name in (*PARTS, 'residual', 'total'):
        lines.append(f'    {labels[name]:<46}{s["rms"][name]:>8.4g}   {s["share"][name]:>8.1%}')
    lines.append(f'    (UAV position: x/y {s["uav_position_rms"]["xy"]:.4g} m, '
                 f'z {s["uav_position_rms"]["z"]:.4g} m RMS); relative residual '
                 f'{s["relative_residual"]:.2%} ({s["samples"]} samples)')
    return '\n'.join(lines)
