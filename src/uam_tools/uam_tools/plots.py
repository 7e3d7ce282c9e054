"""The paper's figures from any set of runs (Figs. 5-11), drawn with matplotlib to PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')  # files only; no display here or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uam_core.metrics import INPUT_NAMES, normalise  # noqa: E402

# The paper's colours: desired blue, PID yellow, STWCA green.
COLOURS = {'desired': 'tab:blue', 'pid': 'goldenrod', 'stwca': 'tab:green'}
LABELS = {'pid': 'PID', 'stwca': 'STWCA'}


def _colour(ctrl):
    return COLOURS.get(ctrl, None)


def trajectory_3d(runs, path):
    """Fig. 5: 3D end-effector trajectory against the desired one."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection='3d')
    first = runs[0]
    ax.plot(*first.kappa_d[:, :3].T, color=COLOURS['desired'], label='desired')
    for r in runs:
        ax.plot(*r.ee_pos.T, color=_colour(r.controller), label=LABELS.get(r.controller,
                                                                            r.controller))
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.set_title(f'End-effector trajectory ({first.scenario})')
    ax.legend()
    return _save(fig, path)


def errors_vs_time(runs, path):
    """Figs. 6, 8, 9: position and rotation error of the end effector against time."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for r in runs:
        e_pos, e_rot = r.errors()
        lab = LABELS.get(r.controller, r.controller)
        a1.plot(r.t, e_pos, color=_colour(r.controller), label=lab)
        a2.plot(r.t, e_rot, color=_colour(r.controller), label=lab)
    a1.set_ylabel('position error [m]')
    a2.set_ylabel('rotation error [rad]')
    a2.set_xlabel('time [s]')
    a1.set_title(f'End-effector tracking error ({runs[0].scenario})')
    a1.legend()
    return _save(fig, path)


def inputs_vs_time(runs, path):
    """Fig. 7: UAV force and torques, joint torques against time."""
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for r in runs:
        u = np.hstack((r.wrench, r.effort))
        for i, ax in enumerate(axes.flat):
            ax.plot(r.t, u[:, i], color=_colour(r.controller),
                    label=LABELS.get(r.controller, r.controller), lw=0.8)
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
        ax.bar(x + i * w, [table[g].get(c, 0.0) for g in groups], w, color=_colour(c),
               label=LABELS.get(c, c))
    ax.set_xticks(x + w * (len(ctrls) - 1) / 2, groups, rotation=20)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)


def normalised_rmse(metrics, path):
    """Fig. 10: per scenario, pos and rot RMSE divided by the largest of the controllers."""
    table = {}
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for key in ('pos_rmse', 'rot_rmse'):
            vals = {m['controller']: m[key] for m in metrics if m['scenario'] == scen}
            table[f'{scen}\n{key[:3]}'] = normalise(vals)
    return _bars(table, 'normalised RMSE', 'End-effector normalised RMSE', path)


def normalised_variation(metrics, path):
    """Fig. 11: total variation of each input, normalised across controllers."""
    table = {}
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for name in INPUT_NAMES:
            vals = {m['controller']: m['variation'][name] for m in metrics
                    if m['scenario'] == scen}
            table[f'{scen}\n{name}'] = normalise(vals)
    return _bars(table, 'normalised variation', 'Normalised force and torque variation', path)


def paper_figures(runs, out_dir) -> list[Path]:
    """All figures for a set of runs (any scenarios and controllers) into out_dir."""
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
    return files


def _save(fig, path) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
