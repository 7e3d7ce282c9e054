"""Offline analysis of recorded runs, without rclpy: bag -> RunData -> metrics and figures.

Reads the end-effector pose (/uam/ee_pose), the desired pose (/uam/ee_desired) and the
commands (/uam/cmd/wrench, /uam/cmd/arm_effort), aligned on their header stamps (all are
stamped with the tick time t_k). A damaged or cut-short file is read up to the first
damaged record and what was recovered is analysed, with a warning.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uam_core.kinematics import euler_zyx

from uam_runtime import cdr
from uam_runtime import topics as T

from . import bag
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


class AnalysisError(Exception):
    """A file that cannot be analysed: one line naming the file and what is missing."""


def read_run(path, warn=None) -> RunData:
    """A RunData from a bag recorded by the graph or by batch mode."""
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
    series: dict[str, dict[int, tuple]] = {t: {} for t in NEEDED}
    try:
        with bag.BagReader(path, recover=recover) as reader:
            messages = list(reader.chunk_messages(NEEDED) if not recover
                            else reader.messages(NEEDED))
    except bag.BagError as exc:
        if recover:
            raise
        # a corrupt chunk in a complete file: what the other chunks hold is still analysed
        report = bag.check(path)
        if warn is not None:
            warn(f'{exc}; analysing the {report.message_count} messages recovered')
        recover = True
        with bag.BagReader(path, recover=True) as reader:
            messages = list(reader.messages(NEEDED))
    if not recover and warn is not None:
        # the statistics are written at close: a file whose chunks hold fewer messages
        # than they say was damaged afterwards, or closed by a writer that lost some
        read = {t: 0 for t in NEEDED}
        for topic, *_ in messages:
            read[topic] += 1
        short = {t: (summary['topics'][t]['count'], n) for t, n in read.items()
                 if t in summary['topics'] and summary['topics'][t]['count'] != n}
        if short:
            t, (said, n) = next(iter(short.items()))
            warn(f'{path}: the summary counts {said} messages on {t} but the file holds {n}'
                 f'{f" (and {len(short) - 1} more topics differ)" if len(short) > 1 else ""}')
    for topic, msgtype, _, data in messages:
        if msgtype != T.TOPICS[topic]:
            raise AnalysisError(f'{path}: {topic} is {msgtype}, expected {T.TOPICS[topic]}')
        try:
            stamp, values = _DECODE[topic](data)
        except ValueError as exc:
            raise AnalysisError(f'{path}: {topic}: malformed message: {exc}') from None
        series[topic][stamp] = values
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
    ee_rot = np.array([T.rotation_from_quat(*q) for q in pose[:, 3:7]]).reshape(n, 3, 3)
    kappa_d = np.zeros((n, 6))
    kappa_d[:, :3] = des[:, :3]
    kappa_d[:, 3:] = [euler_zyx(T.rotation_from_quat(*q)) for q in des[:, 3:7]]
    scenario = info_meta.get('scenario', path.stem)
    controller = info_meta.get('controller', '?')
    return RunData(scenario, controller, t, ee_pos, ee_rot, kappa_d, wrench, effort,
                   {'source': info_meta.get('source', '?'), 'path': str(path),
                    'plant': info_meta.get('plant', '?'), 'recovered': recover})


def metrics_of(path, warn=None) -> dict:
    run = read_run(path, warn)
    m = run.metrics()
    m['file'] = str(path)
    m['source'] = run.extra.get('source', '?')
    m['plant'] = run.extra.get('plant', '?')
    m['complete'] = not run.extra.get('recovered', False)
    return m


def compare_table(metrics: list[dict]) -> str:
    """Side-by-side metrics of several runs."""
    names = [f"{m['scenario']}/{m['controller']}" for m in metrics]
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

