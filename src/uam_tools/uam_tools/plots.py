"""The paper's figures from any set of runs (Figs. 5-11), drawn with matplotlib to PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')  # files only; no display here or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uam_core.metrics import INPUT_NAMES, normalise  # noqa: E402

# The paper's colours: desired blue, PID yellow, STWCA green.
COLOURS = {'desired': 'tab:blue', 'pid': 'goldenrod', 'stwca': 'tab:green',
           'implicit_stw': 'tab:purple'}
LABELS = {'pid': 'PID', 'stwca': 'STWCA', 'implicit_stw': 'implicit STW'}


def _colour(ctrl):
    return COLOURS.get(ctrl.split(' (')[0], None)  # ('stwca (2)': a repeated case)


def _labels(runs) -> list[str]:
    """Return a legend entry per run.

    A legend entry per run: the controller, numbered when several runs share it (two
    bags of the same case would otherwise read as one).
    """
    base = [LABELS.get(r.controller, r.controller) for r in runs]
    seen: dict[str, int] = {}
    out = []
    for b in base:
        seen[b] = seen.get(b, 0) + 1
        out.append(b if base.count(b) == 1 else f'{b} ({seen[b]})')
    return out


def _gapped(t: np.ndarray, y: np.ndarray):
    """Return `t`, `y` with a NaN row wherever ticks are missing.

    `t`, `y` with a NaN row wherever ticks are missing (a lost chunk of a damaged bag,
    ticks real-time mode skipped), so that a line is broken there, not drawn straight
    across what was never recorded.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(t) < 3:
        return t, y
    dt = np.diff(t)
    step = np.median(dt)
    cut = np.nonzero(dt > 1.5 * step)[0] + 1
    if not len(cut):
        return t, y
    nan_row = np.full((len(cut),) + y.shape[1:], np.nan)
    return np.insert(t, cut, np.nan), np.insert(y, cut, nan_row, axis=0)


def trajectory_3d(runs, path):
    """Draw Fig. 5: the 3D end-effector trajectory against the desired one.

    :param runs: the runs (uam_tools.runs.RunData), one line each.
    :param path: the PNG to write.
    :return: the path written.
    """
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection='3d')
    first = runs[0]
    ax.plot(*first.kappa_d[:, :3].T, color=COLOURS['desired'], label='desired')
    for r, lab in zip(runs, _labels(runs)):
        ax.plot(*_gapped(r.t, r.ee_pos)[1].T, color=_colour(r.controller), label=lab)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(f'End-effector trajectory ({first.scenario})')
    ax.legend()
    return _save(fig, path)


def errors_vs_time(runs, path):
    """Draw Figs. 6, 8, 9: position and rotation error of the end effector against time.

    :param runs: the runs (uam_tools.runs.RunData), one line each.
    :param path: the PNG to write.
    :return: the path written.
    """
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for r, lab in zip(runs, _labels(runs)):
        e_pos, e_rot = r.errors()
        a1.plot(*_gapped(r.t, e_pos), color=_colour(r.controller), label=lab)
        a2.plot(*_gapped(r.t, e_rot), color=_colour(r.controller), label=lab)
    a1.set_ylabel('position error [m]')
    a2.set_ylabel('rotation error [rad]')
    a2.set_xlabel('time [s]')
    a1.set_title(f'End-effector tracking error ({runs[0].scenario})')
    a1.legend()
    return _save(fig, path)


def inputs_vs_time(runs, path):
    """Draw Fig. 7: UAV force and torques, joint torques against time.

    :param runs: the runs (uam_tools.runs.RunData), one line each.
    :param path: the PNG to write.
    :return: the path written.
    """
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for r, lab in zip(runs, _labels(runs)):
        t, u = _gapped(r.t, np.hstack((r.wrench, r.effort)))
        for i, ax in enumerate(axes.flat):
            ax.plot(t, u[:, i], color=_colour(r.controller), label=lab, lw=0.8)
            ax.set_ylabel(INPUT_NAMES[i] + (' [N]' if i == 0 else ' [N m]'))
    axes[0, 0].legend()
    for ax in axes[-1]:
        ax.set_xlabel('time [s]')
    fig.suptitle(f'Forces and torques ({runs[0].scenario})')
    return _save(fig, path)


def _bars(table, ylabel, title, path):
    """Grouped bars: table = {group: {controller: value}}."""
    groups = list(table)
    ctrls = sorted({c for g in table.values() for c in g})
    x = np.arange(len(groups))
    w = 0.8 / max(1, len(ctrls))
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(groups)), 4))
    for i, c in enumerate(ctrls):
        base, _, n = c.partition(' (')
        ax.bar(x + i * w, [table[g].get(c, 0.0) for g in groups], w, color=_colour(c),
               label=LABELS.get(base, base) + (f' ({n}' if n else ''),
               alpha=1.0 if not n or n.startswith('1') else 0.6)
    ax.set_xticks(x + w * (len(ctrls) - 1) / 2, groups, rotation=20)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)


def _run_keys(metrics) -> list[str]:
    """Return a bar key per run.

    A bar key per run: its controller, numbered when one scenario has it twice (two
    bags of the same case would otherwise leave one bar).
    """
    keys, seen = [], {}
    for m in metrics:
        same = sum(1 for o in metrics if (o['scenario'], o['controller'])
                   == (m['scenario'], m['controller']))
        n = seen[m['scenario'], m['controller']] = seen.get((m['scenario'],
                                                             m['controller']), 0) + 1
        keys.append(m['controller'] if same == 1 else f'{m["controller"]} ({n})')
    return keys


def normalised_rmse(metrics, path):
    """Draw Fig. 10: per scenario, pos and rot RMSE divided by the largest of the controllers.

    :param metrics: the runs' metrics (scenario, controller and the metric's values).
    :param path: the PNG to write.
    :return: the path written.
    """
    table = {}
    keys = _run_keys(metrics)
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for key in ('pos_rmse', 'rot_rmse'):
            vals = {k: m[key] for k, m in zip(keys, metrics) if m['scenario'] == scen}
            table[f'{scen}\n{key[:3]}'] = normalise(vals)
    return _bars(table, 'normalised RMSE', 'End-effector normalised RMSE', path)


def normalised_variation(metrics, path):
    """Draw Fig. 11: total variation of each input, normalised across controllers.

    :param metrics: the runs' metrics (scenario, controller and the metric's values).
    :param path: the PNG to write.
    :return: the path written.
    """
    table = {}
    keys = _run_keys(metrics)
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for name in INPUT_NAMES:
            vals = {k: m['variation'][name] for k, m in zip(keys, metrics)
                    if m['scenario'] == scen}
            table[f'{scen}\n{name}'] = normalise(vals)
    return _bars(table, 'normalised variation', 'Normalised force and torque variation', path)


SPLIT_LABELS = {'uav_position': 'UAV position', 'uav_attitude': 'UAV attitude',
                'joints': 'joint angles', 'reference': 'CLIK reference',
                'residual': 'residual (2nd order)'}


def error_split_figure(runs, path):
    """Draw where the position error comes from (uam_core.error_split).

    Per run, the RMS of each part (log scale, left) and its share of the mean squared error
    (right).

    :param runs: RunData with the split computed (extra 'error_split', from
        uam_tools.analysis.error_split_of).
    :param path: the PNG to write.
    :return: the path, or None when no run has a split.
    """
    runs = [r for r in runs if r.extra.get('error_split')]
    if not runs:
        return None
    names = [f'{r.scenario}\n{LABELS.get(r.controller, r.controller)}' for r in runs]
    parts = list(SPLIT_LABELS)
    x = np.arange(len(runs))
    w = 0.8 / len(parts)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for i, part in enumerate(parts):
        rms = [r.extra['error_split']['rms'][part] for r in runs]
        share = [100.0 * r.extra['error_split']['share'][part] for r in runs]
        a1.bar(x + i * w, np.maximum(rms, 1e-9), w, label=SPLIT_LABELS[part])
        a2.bar(x + i * w, share, w, label=SPLIT_LABELS[part])
    a1.plot(x + w * (len(parts) - 1) / 2, [r.extra['error_split']['rms']['total'] for r in runs],
            'k_', ms=30, mew=2, ls='none', label='total')
    a1.set_yscale('log')
    a1.set_ylabel('RMS of the part [m]')
    a2.set_ylabel('share of the mean squared error [%]')
    for ax in (a1, a2):
        ax.set_xticks(x + w * (len(parts) - 1) / 2, names, fontsize=8)
    fig.suptitle('End-effector position error by source (first order, eq. 19)')
    handles, labels = a1.get_legend_handles_labels()
    fig.tight_layout(rect=(0.0, 0.08, 1.0, 1.0))
    fig.legend(handles, labels, loc='lower center', ncol=len(labels), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def paper_figures(runs, out_dir) -> list[Path]:
    """Draw all figures for a set of runs (any scenarios and controllers) into out_dir.

    :param runs: the runs (uam_tools.runs.RunData).
    :param out_dir: the folder (made if missing).
    :return: the figures written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    by_scen = {}
    for r in runs:
        by_scen.setdefault(r.scenario, []).append(r)
    files = []
    fig_no = {'nominal': 6, 'uav_force_x': 8, 'tip_mass': 9}
    for scen, rs in by_scen.items():
        n = fig_no.get(scen)
        tag = f'fig{n}_' if n else ''
        files.append(errors_vs_time(rs, out / f'{tag}errors_{scen}.png'))
        if scen == 'nominal' or len(by_scen) == 1:
            files.append(trajectory_3d(rs, out / f'fig5_trajectory_{scen}.png'))
            files.append(inputs_vs_time(rs, out / f'fig7_inputs_{scen}.png'))
    metrics = [r.metrics() for r in runs]
    files.append(normalised_rmse(metrics, out / 'fig10_normalised_rmse.png'))
    files.append(normalised_variation(metrics, out / 'fig11_normalised_variation.png'))
    from .analysis import error_split_of
    for r in runs:
        if 'error_split' not in r.extra:
            r.extra['error_split'] = error_split_of(r)
    split = error_split_figure(runs, out / 'error_split.png')
    if split is not None:
        files.append(split)
    return files


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
