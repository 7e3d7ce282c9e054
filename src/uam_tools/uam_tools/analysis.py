"""Offline analysis of recorded runs, without rclpy: bag -> RunData -> metrics and figures.

Reads the end-effector pose (/uam/ee_pose), the desired pose (/uam/ee_desired) and the
commands (/uam/cmd/wrench, /uam/cmd/arm_effort), aligned on their header stamps (all are
stamped with the tick time t_k). A damaged or cut-short file is read up to the first
damaged record and what was recovered is analysed, with a warning.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from uam_core.kinematics import euler_zyx

from . import bag
from . import topics as T
from .runs import RunData

NEEDED = ('/uam/ee_pose', '/uam/ee_desired', '/uam/cmd/wrench', '/uam/cmd/arm_effort')


class AnalysisError(Exception):
    """A file that cannot be analysed: one line naming the file and what is missing."""


def read_run(path, warn=None) -> RunData:
    """A RunData from a bag recorded by the graph or by batch mode."""
    path = Path(path)
    report = bag.check(path)  # raises BagError for missing/foreign/empty files
    recover = not report.readable
    if recover and warn is not None:
        warn(f'{path}: {report.error or "incomplete file"}; analysing the '
             f'{sum(report.messages.values())} messages recovered')
    info_meta = report.metadata.get('uam_run', {}) if hasattr(report, 'metadata') else {}
    series: dict[str, dict[int, object]] = {t: {} for t in NEEDED}
    types_seen = {}
    for topic, msgtype, _, data in bag.read_messages(path, NEEDED, recover=recover):
        if msgtype != T.TOPICS[topic]:
            raise AnalysisError(f'{path}: {topic} is {msgtype}, expected {T.TOPICS[topic]}')
        types_seen[topic] = msgtype
        msg = bag.deserialize(msgtype, data)
        series[topic][T.stamp_ns(msg)] = msg
    missing = [t for t in NEEDED if not series[t]]
    if missing:
        raise AnalysisError(f'{path}: no messages on {", ".join(missing)} '
                            f'(not a uam run, or recorded without these topics)')
    stamps = sorted(set.intersection(*(set(series[t]) for t in NEEDED)))
    if not stamps:
        raise AnalysisError(f'{path}: the topics {", ".join(NEEDED)} share no time stamp')
    n = len(stamps)
    t = np.array(stamps, dtype=float) * 1e-9
    ee_pos, ee_rot = np.zeros((n, 3)), np.zeros((n, 3, 3))
    kappa_d, wrench, effort = np.zeros((n, 6)), np.zeros((n, 4)), np.zeros((n, 2))
    for i, ns in enumerate(stamps):
        pe = series['/uam/ee_pose'][ns].pose
        ee_pos[i] = (pe.position.x, pe.position.y, pe.position.z)
        ee_rot[i] = T.rotation_from_quat(*T.quat_tuple(pe.orientation))
        pd = series['/uam/ee_desired'][ns].pose
        kappa_d[i, :3] = (pd.position.x, pd.position.y, pd.position.z)
        kappa_d[i, 3:] = euler_zyx(T.rotation_from_quat(*T.quat_tuple(pd.orientation)))
        w = series['/uam/cmd/wrench'][ns].wrench
        wrench[i] = (w.force.z, w.torque.x, w.torque.y, w.torque.z)
        e = series['/uam/cmd/arm_effort'][ns].effort
        if len(e) != 2:
            raise AnalysisError(f'{path}: /uam/cmd/arm_effort at t={ns * 1e-9:.4f}s has '
                                f'{len(e)} efforts, expected 2')
        effort[i] = e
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


def to_json(m: dict) -> str:
    return json.dumps(m)
