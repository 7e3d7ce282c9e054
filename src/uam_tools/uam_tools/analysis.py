"""Offline analysis of recorded runs, without rclpy: bag -> RunData -> metrics and figures.

Reads the end-effector pose (/uam/ee_pose), the desired pose (/uam/ee_desired) and the
commands (/uam/cmd/wrench, /uam/cmd/arm_effort), aligned on their header stamps (all are
stamped with the tick time t_k). When the bag also holds the state (/uam/odom,
/uam/joint_states) and the CLIK's references (/uam/reference/base, /uam/reference/arm),
the position error is split by source (uam_core.error_split) with the model the run's
parameters describe. A damaged or cut-short file is read up to the first
damaged record and what was recovered is analysed, with a warning.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from uam_core import error_split
from uam_core.kinematics import Kinematics
from uam_core.model import UamModel
from uam_core.physical import PhysicalParams

from uam_runtime import cdr
from uam_runtime import topics

from . import bag
from .results import format_metrics
from .runs import RunData

NEEDED = ('/uam/ee_pose', '/uam/ee_desired', '/uam/cmd/wrench', '/uam/cmd/arm_effort')


def _wrench(data: bytes):
    stamp, (_, _, fz, tx, ty, tz) = cdr.read_wrench_stamped(data)
    return stamp, (fz, tx, ty, tz)  # U1 = force.z, U2..U4 = torque


def _effort(data: bytes):
    stamp, _, _, _, effort = cdr.read_joint_state(data)
    return stamp, effort


# The four message types analysis reads, decoded straight from their CDR bytes by
# uam_runtime.cdr (reading only the fields needed): deserialising the 120,000 messages of a
# 30 s run with rosbags takes seconds.
_DECODE = {'/uam/ee_pose': cdr.read_pose_stamped, '/uam/ee_desired': cdr.read_pose_stamped,
           '/uam/cmd/wrench': _wrench, '/uam/cmd/arm_effort': _effort}
# Read when present, for the split of the position error (a run recorded without them
# is analysed without it).
STATE = ('/uam/odom', '/uam/joint_states', '/uam/reference/base', '/uam/reference/arm')
READ = NEEDED + STATE

# The doubles the split takes from each state topic, as the uam_runtime.cdr readers give
# them: read in bulk (see _bulk) and turned into q, zeta_r columns by _STATE_COLUMNS.
_RAW = {'/uam/odom': lambda d: (lambda s, pose, _: (s, pose))(*cdr.read_odometry(d)),
        '/uam/joint_states': lambda d: (lambda s, _, pos, v, e: (s, pos))(
            *cdr.read_joint_state(d)),
        '/uam/reference/base': lambda d: (lambda s, tr, v, a: (s, (*tr[0:3], *tr[5:7])))(
            *cdr.read_multi_dof_trajectory(d)),
        '/uam/reference/arm': lambda d: (lambda s, _, pos, v, a: (s, pos))(
            *cdr.read_joint_trajectory(d))}


def _bulk(datas: list[bytes], raw) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps [ns], N x k doubles) of messages of one topic at once, or None.

    The per-message CDR readers cost about 10 us a message, most of `uam analyze`'s time
    once the state topics are read. Messages of one topic with the same length have the
    same layout (the same frame ids and names), so each double is at one byte offset in
    all of them: the offsets are found in a few messages decoded by `raw` (a value's bytes
    at the same place in each), the columns read with numpy, and the result checked
    against `raw` on a sample. Anything unusual (little-endian CDR only, lengths that
    differ, an offset not unique, a check that fails) returns None: the caller decodes
    message by message.
    """
    n = len(datas)
    size = len(datas[0]) if n else 0
    if n < 2 or any(len(d) != size for d in datas) or datas[0][:2] != b'\x00\x01':
        return None
    probes = sorted({0, 1, n // 3, n // 2, n - 1})
    decoded = {i: raw(datas[i]) for i in probes}
    k = len(decoded[0][1])
    offsets, last = [], -8
    for j in range(k):
        common = None
        for i in probes:
            pattern, found, at = struct.pack('<d', decoded[i][1][j]), set(), -1
            while (at := datas[i].find(pattern, at + 1)) >= 0:
                found.add(at)
            common = found if common is None else common & found
        # The readers give the doubles in the message's order: a value that also appears
        # elsewhere (a zero quaternion component in every probe) is the first place after
        # the previous one; a wrong guess fails the check below.
        after = sorted(o for o in (common or ()) if o >= last + 8)
        if not after:
            return None
        last = after[0]
        offsets.append(last)
    buf = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(n, size)
    values = np.stack([buf[:, o:o + 8].copy().view('<f8')[:, 0] for o in offsets], axis=1)
    stamps = (buf[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64) * 1_000_000_000
              + buf[:, 8:12].copy().view('<u4')[:, 0])
    for i in (*probes, *range(0, n, max(1, n // 50))):
        stamp, vals = raw(datas[i])
        if stamp != stamps[i] or tuple(values[i]) != tuple(vals):
            return None
    return stamps, values


def _state_columns(topic: str, values: np.ndarray) -> np.ndarray:
    """The q or zeta_r columns of a state topic's raw doubles (see _RAW)."""
    if topic == '/uam/odom':  # x y z qx qy qz qw -> x y z psi theta phi
        x, y, z, w = values[:, 3], values[:, 4], values[:, 5], values[:, 6]
        phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        s = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
        theta = np.arctan2(s, np.sqrt(1.0 - s * s))
        psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.column_stack((values[:, 0:3], psi, theta, phi))
    if topic == '/uam/reference/base':  # x y z qz qw -> x y z psi (signals.yaw_from_quat)
        z, w = values[:, 3], values[:, 4]
        psi = np.where(w >= 0.0, 2.0 * np.arctan2(z, w), 2.0 * np.arctan2(-z, -w))
        return np.column_stack((values[:, 0:3], psi))
    if values.shape[1] != 2:
        raise ValueError(f'expected 2 joint positions, got {values.shape[1]}')
    return values


class AnalysisError(Exception):
    """A file that cannot be analysed: one line naming the file and what is missing."""


def read_run(path, warn=None, state: bool = True) -> RunData:
    """Return the run a bag recorded (by the graph or by batch mode) as a RunData.

    A bag without a summary (cut short) or with a corrupt chunk is read as far as it can be,
    with a warning.

    :param path: the bag.
    :param warn: called with a line for each problem of the bag (damage, a run that did not
        complete); None: not said.
    :param state: also read the UAV and joint state and the CLIK's references (when the bag
        has them, as extra 'q' and 'zeta_r', for :func:`error_split_of`); False reads only
        what the metrics need.
    :return: the run: time [s], end-effector pose [m], desired pose, commands.
    :raises AnalysisError: for a bag that is not a run (a topic missing, of another type,
        malformed).
    :raises uam_tools.bag.BagError: for a file that cannot be read.
    """
    wanted = READ if state else NEEDED
    path = Path(path)
    summary = bag.info(path)  # raises BagError for missing/foreign/empty files
    recover = not summary['summary_present']
    if recover:
        report = bag.check(path)
        if warn is not None:
            warn(f'{path}: {report.error or "incomplete file"}; analysing the '
                 f'{sum(report.messages.values())} messages recovered')
        info_meta = report.metadata.get('uam_run', {})
    else:
        info_meta = summary['metadata'].get('uam_run', {})
    status = (report.metadata if recover else summary['metadata']).get('uam_run_status', {})
    if status.get('complete') == 'false' and warn is not None:
        warn(f'{path}: the run it recorded was not complete: {status.get("problems", "")}')
    elif not status and info_meta.get('source') == 'graph' and warn is not None:
        warn(f'{path}: no run status: the recorder did not finish this bag')
    series: dict[str, dict[int, tuple]] = {t: {} for t in wanted}
    try:
        with bag.BagReader(path, recover=recover) as reader:
            messages = list(reader.chunk_messages(wanted) if not recover
                            else reader.messages(wanted))
    except bag.BagError as exc:
        if recover:
            raise
        # a corrupt chunk in a complete file: what the other chunks hold is still analysed
        report = bag.check(path)
        if warn is not None:  # every damaged record, as bag check names them
            warn(f'{path}: {report.error or exc}; analysing the {report.message_count} '
                 f'messages recovered')
        recover = True
        with bag.BagReader(path, recover=True) as reader:
            messages = list(reader.messages(wanted))
    if not recover and warn is not None:
        # the statistics are written at close: a file whose chunks hold fewer messages
        # than they say was damaged afterwards, or closed by a writer that lost some
        read = {t: 0 for t in wanted}
        for topic, *_ in messages:
            read[topic] += 1
        short = {t: (summary['topics'][t]['count'], n) for t, n in read.items()
                 if t in summary['topics'] and summary['topics'][t]['count'] != n}
        if short:
            t, (said, n) = next(iter(short.items()))
            warn(f'{path}: the summary counts {said} messages on {t} but the file holds {n}'
                 f'{f" (and {len(short) - 1} more topics differ)" if len(short) > 1 else ""}')
    raw: dict[str, list[bytes]] = {t: [] for t in wanted}
    for topic, msgtype, _, data in messages:
        if msgtype != topics.TOPICS[topic]:
            raise AnalysisError(f'{path}: {topic} is {msgtype}, expected {topics.TOPICS[topic]}')
        raw[topic].append(data)
    raw_state = {t: raw[t] for t in STATE if t in raw}
    for topic in NEEDED:
        series[topic] = _series(path, topic, raw[topic])
    missing = [t for t in NEEDED if not series[t]]
    if missing:
        raise AnalysisError(f'{path}: no messages on {", ".join(missing)} '
                            f'(not a uam run, or recorded without these topics)')
    stamps = sorted(set.intersection(*(set(series[t]) for t in NEEDED)))
    if not stamps:
        raise AnalysisError(f'{path}: the topics {", ".join(NEEDED)} share no time stamp')
    n = len(stamps)
    t = np.array(stamps, dtype=float) * 1e-9
    pose = np.array([series['/uam/ee_pose'][ns] for ns in stamps])
    des = np.array([series['/uam/ee_desired'][ns] for ns in stamps])
    wrench = np.array([series['/uam/cmd/wrench'][ns] for ns in stamps])
    effort_rows = [series['/uam/cmd/arm_effort'][ns] for ns in stamps]
    bad = next((i for i, e in enumerate(effort_rows) if len(e) != 2), None)
    if bad is not None:
        raise AnalysisError(f'{path}: /uam/cmd/arm_effort at t={t[bad]:.4f}s has '
                            f'{len(effort_rows[bad])} efforts, expected 2')
    effort = np.array(effort_rows, dtype=float).reshape(n, 2)
    for name, arr in (('/uam/ee_pose', pose), ('/uam/ee_desired', des)):
        norms = np.linalg.norm(arr[:, 3:7], axis=1)
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1) | (norms < 1e-12))
        if len(bad):
            raise AnalysisError(f'{path}: {name} at t={t[bad[0]]:.4f}s: non-finite value or '
                                f'zero quaternion')
    ee_pos = pose[:, :3]
    ee_rot = _rotations(pose[:, 3:7])
    kappa_d = np.zeros((n, 6))
    kappa_d[:, :3] = des[:, :3]
    kappa_d[:, 3:] = _euler_zyx(_rotations(des[:, 3:7]))
    scenario = info_meta.get('scenario', path.stem)
    controller = info_meta.get('controller', '?')
    extra = {'source': info_meta.get('source', '?'), 'path': str(path),
             'plant': info_meta.get('plant', '?'), 'recovered': recover}
    if state and len(raw_state) == len(STATE) and all(raw_state.values()):
        cols = {topic: _state_series(path, topic, raw_state[topic], stamps)
                for topic in STATE}
        if all(c is not None for c in cols.values()):
            extra['q'] = np.hstack((cols['/uam/odom'], cols['/uam/joint_states']))
            extra['zeta_r'] = np.hstack((cols['/uam/reference/base'],
                                         cols['/uam/reference/arm']))
    try:
        extra['parameters'] = json.loads(info_meta['parameters'])
    except (KeyError, TypeError, ValueError):
        pass
    return RunData(scenario, controller, t, ee_pos, ee_rot, kappa_d, wrench, effort, extra)


def _rotations(quats: np.ndarray) -> np.ndarray:
    """N x 3 x 3 rotation matrices of N quaternions x, y, z, w (each normalised first).

    uam_runtime.topics.rotation_from_quat row by row, in one numpy pass.
    """
    q = quats / np.linalg.norm(quats, axis=1)[:, None]
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                    axis=1).reshape(-1, 3, 3)


def _euler_zyx(R: np.ndarray) -> np.ndarray:
    """N x 3 (phi, theta, psi) of N rotation matrices (uam_core.kinematics.euler_zyx)."""
    return np.column_stack((np.arctan2(R[:, 2, 1], R[:, 2, 2]),
                            np.arctan2(-R[:, 2, 0], np.hypot(R[:, 2, 1], R[:, 2, 2])),
                            np.arctan2(R[:, 1, 0], R[:, 0, 0])))


def _series(path, topic: str, datas: list[bytes]) -> dict[int, tuple]:
    """{stamp [ns]: the values :data:`_DECODE` reads} of one topic's messages.

    In bulk when the messages share one layout (:func:`_bulk`; a 30 s run's 120,000
    messages one by one cost seconds), else message by message; the last message of a
    stamp wins either way.

    :raises AnalysisError: for a malformed message.
    """
    decode = _DECODE[topic]
    try:
        bulk = _bulk(datas, decode)
        if bulk is not None:
            return dict(zip(bulk[0].tolist(), map(tuple, bulk[1].tolist())))
        return dict(decode(d) for d in datas)
    except ValueError as exc:
        raise AnalysisError(f'{path}: {topic}: malformed message: {exc}') from None


def _state_series(path, topic: str, datas: list[bytes], stamps: list[int]):
    """One state topic's q or zeta_r columns at `stamps`, or None if a stamp is missing.

    Raises AnalysisError for a malformed message.
    """
    try:
        bulk = _bulk(datas, _RAW[topic])
        if bulk is None:  # message by message
            rows = dict(_RAW[topic](d) for d in datas)
            at = list(rows)
            values = np.array([rows[ns] for ns in at], dtype=float)
        else:
            at, values = bulk[0].tolist(), bulk[1]
        columns = _state_columns(topic, values.reshape(len(at), -1))
    except ValueError as exc:
        raise AnalysisError(f'{path}: {topic}: malformed message: {exc}') from None
    index = dict(zip(at, range(len(at))))  # the last message of a stamp, as for the others
    rows = [index.get(ns) for ns in stamps]
    if any(r is None for r in rows):
        return None
    return columns[rows]


def error_split_of(run: RunData, p: dict | None = None) -> dict | None:
    """Return the split of a run's position error by source (uam_core.error_split), summarised.

    :param run: the run, with extra 'q' (N x 8) and 'zeta_r' (N x 6) (batch runs and bags that
        hold the state and reference topics have them).
    :param p: the run's parameters, for the model's arm geometry (default: the ones the bag
        recorded).
    :return: error_split.summarise's dict, or None when the run lacks the state, the
        references or the parameters.
    :raises AnalysisError: if the parameters do not describe a model.
    """
    p = run.extra.get('parameters') if p is None else p
    if p is None or 'q' not in run.extra or 'zeta_r' not in run.extra:
        return None
    try:
        kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
    except (KeyError, TypeError, ValueError) as exc:
        raise AnalysisError(f'{run.extra.get("path", run.scenario)}: the recorded parameters '
                            f'do not describe the model ({exc})') from None
    q = run.extra['q']
    parts = error_split.split_position_error(
        kin, q, error_split.reference_configuration(q, run.extra['zeta_r']), run.kappa_d[:, :3])
    run.extra['error_parts'] = parts
    return error_split.summarise(parts)


def metrics_of(path, warn=None) -> dict:
    """Return the metrics of a recorded run and the split of its position error.

    :param path: the bag.
    :param warn: called with a line for each problem the bag has (damage, an incomplete run).
    :return: the metrics (uam_tools.runs.RunData.metrics) with ``file``, ``source``, ``plant``,
        ``complete``, ``error_split`` and, when the bag recorded it, ``trajectory``.
    :raises AnalysisError: for a file that is not a run.
    :raises uam_tools.bag.BagError: for a file that cannot be read.
    """
    run = read_run(path, warn)
    m = run.metrics()
    m['file'] = str(path)
    m['source'] = run.extra.get('source', '?')
    m['plant'] = run.extra.get('plant', '?')
    m['complete'] = not run.extra.get('recovered', False)
    m['error_split'] = error_split_of(run)
    trajectory = (run.extra.get('parameters') or {}).get('trajectory')
    if trajectory is not None:  # bags record their parameters; older ones may not
        m['trajectory'] = trajectory
    return m


def format_analysis(m: dict) -> str:
    """Return `uam analyze`'s text: the metrics and the split of the position error.

    :param m: a dict of :func:`metrics_of`.
    :return: the lines as one string.
    """
    text = format_metrics(m)
    split = m.get('error_split')
    return text + '\n' + (error_split.format_split(split) if split else
                          '  position error by source: not available (the bag lacks the '
                          'state, the references or the parameters)')


def run_label(m: dict) -> str:
    """Return a run's name in tables: scenario/controller, and /trajectory but the helix's.

    As `uam batch`'s default CSV name: the helix, the default trajectory, is left out
    (the names runs always had), as is a trajectory the bag did not record.

    :param m: a run's metrics (:func:`metrics_of`).
    :return: e.g. ``nominal/stwca`` (the helix) or ``nominal/stwca/lemniscate``.
    """
    trajectory = m.get('trajectory')
    tail = '' if trajectory in (None, 'helix') else f'/{trajectory}'
    return f"{m['scenario']}/{m['controller']}{tail}"


def compare_table(metrics: list[dict]) -> str:
    """Return the side-by-side metrics of several runs, one column each.

    :param metrics: the runs' metrics (:func:`metrics_of`); a run's ``label`` names its
        column (default :func:`run_label`).
    :return: the table's lines as one string.
    """
    names = [m.get('label') or run_label(m) for m in metrics]
    width = max(14, *(len(n) for n in names)) + 2
    rows = [' ' * 22 + ''.join(f'{n:>{width}}' for n in names)]

    def row(label, values, fmt):
        rows.append(f'{label:<22}' + ''.join(f'{fmt.format(v):>{width}}' for v in values))
    row('pos RMSE [m]', [m['pos_rmse'] for m in metrics], '{:.5g}')
    row('rot RMSE [rad]', [m['rot_rmse'] for m in metrics], '{:.5g}')
    row('pos max [m]', [m['pos_max'] for m in metrics], '{:.4g}')
    row('rot max [rad]', [m['rot_max'] for m in metrics], '{:.4g}')
    for k in metrics[0]['variation']:
        row(f'variation {k}', [m['variation'][k] for m in metrics], '{:.4g}')
    row('samples', [m['samples'] for m in metrics], '{}')
    return '\n'.join(rows)
