"""Interactive versions of the paper's figures (Figs. 5-11) for the report page, with plotly.

The same runs and metrics as uam_tools.plots (the PNG figures), drawn as plotly figures:
zoom, pan, hover for values, a click on a legend entry hides a run. The page inlines
plotly's bundled JavaScript once (:func:`plotly_script`), so it needs no network. Time
series are thinned to at most MAX_POINTS samples per line (every k-th tick; a 30 s run at
1 kHz keeps every 15th), which the eye cannot tell apart at page width and keeps the page
small; the PNG figures keep every tick.
"""

from __future__ import annotations

import numpy as np

from uam_core.metrics import INPUT_NAMES, normalise

from .plots import COLOURS, LABELS, _colour, _gapped, _labels, _run_keys

MAX_POINTS = 2000  # samples per plotted line at most
_LAYOUT = dict(template='plotly_white', margin=dict(l=60, r=20, t=50, b=50), height=420)


def _thin(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return `t`, `y` thinned to at most MAX_POINTS rows.

    `t`, `y` (rows per tick) with every k-th row, k the smallest that leaves at most
    MAX_POINTS, the last row kept; gaps broken by NaN rows (plots._gapped).
    """
    t, y = _gapped(t, y)
    k = max(1, int(np.ceil(len(t) / MAX_POINTS)))
    idx = np.unique(np.append(np.arange(0, len(t), k), len(t) - 1)) if len(t) else []
    return t[idx], y[idx]


def _list(a) -> list:
    """Floats for JSON, NaN as None (a break in the line)."""
    return [None if not np.isfinite(v) else float(v) for v in np.asarray(a, dtype=float)]


def trajectory_3d(runs):
    """Return Fig. 5: the end-effector paths in 3D, desired and each run's.

    :param runs: the runs (uam_tools.runs.RunData).
    :return: the plotly figure.
    """
    import plotly.graph_objects as go
    fig = go.Figure()
    first = runs[0]
    _, des = _thin(first.t, first.kappa_d[:, :3])
    fig.add_trace(go.Scatter3d(x=_list(des[:, 0]), y=_list(des[:, 1]), z=_list(des[:, 2]),
                               mode='lines', name='desired',
                               line=dict(color=_css(COLOURS['desired']), width=4)))
    for r, lab in zip(runs, _labels(runs)):
        _, p = _thin(r.t, r.ee_pos)
        fig.add_trace(go.Scatter3d(x=_list(p[:, 0]), y=_list(p[:, 1]), z=_list(p[:, 2]),
                                   mode='lines', name=lab,
                                   line=dict(color=_css(_colour(r.controller)), width=3)))
    fig.update_layout(title=f'Fig. 5: end-effector trajectory ({first.scenario})',
                      scene=dict(xaxis_title='x [m]', yaxis_title='y [m]',
                                 zaxis_title='z [m]', aspectmode='data'), **_LAYOUT)
    return fig


def errors_vs_time(runs, number: int | None):
    """Return Figs. 6, 8, 9: end-effector position and rotation error against time.

    :param runs: the runs of one scenario (uam_tools.runs.RunData).
    :param number: the paper's figure number in the title (None: none).
    :return: the plotly figure.
    """
    from plotly.subplots import make_subplots
    import plotly.graph_objects as go
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08)
    for r, lab in zip(runs, _labels(runs)):
        e_pos, e_rot = r.errors()
        colour = _css(_colour(r.controller))
        for row, e in ((1, e_pos), (2, e_rot)):
            t, y = _thin(r.t, e)
            fig.add_trace(go.Scatter(x=_list(t), y=_list(y), mode='lines', name=lab,
                                     legendgroup=lab, showlegend=row == 1,
                                     line=dict(color=colour, width=1.2)), row=row, col=1)
    fig.update_yaxes(title_text='position error [m]', row=1, col=1)
    fig.update_yaxes(title_text='rotation error [rad]', row=2, col=1)
    fig.update_xaxes(title_text='time [s]', row=2, col=1)
    tag = f'Fig. {number}: ' if number else ''
    fig.update_layout(title=f'{tag}end-effector tracking error ({runs[0].scenario})',
                      **_LAYOUT)
    return fig


def inputs_vs_time(runs):
    """Return Fig. 7: the UAV's force and torques and the joint torques against time.

    :param runs: the runs (uam_tools.runs.RunData).
    :return: the plotly figure.
    """
    from plotly.subplots import make_subplots
    import plotly.graph_objects as go
    units = [' [N]'] + [' [N m]'] * (len(INPUT_NAMES) - 1)
    fig = make_subplots(rows=3, cols=2, shared_xaxes=True, vertical_spacing=0.07,
                        subplot_titles=[n + u for n, u in zip(INPUT_NAMES, units)])
    for r, lab in zip(runs, _labels(runs)):
        t, u = _thin(r.t, np.hstack((r.wrench, r.effort)))
        for i in range(len(INPUT_NAMES)):
            fig.add_trace(go.Scatter(x=_list(t), y=_list(u[:, i]), mode='lines', name=lab,
                                     legendgroup=lab, showlegend=i == 0,
                                     line=dict(color=_css(_colour(r.controller)), width=1)),
                          row=i // 2 + 1, col=i % 2 + 1)
    for col in (1, 2):
        fig.update_xaxes(title_text='time [s]', row=3, col=col)
    fig.update_layout(title=f'Fig. 7: forces and torques ({runs[0].scenario})',
                      **{**_LAYOUT, 'height': 640})
    return fig


def _bars(table: dict, ylabel: str, title: str):
    """Grouped bars, table = {group: {run key: value}}, as plots._bars draws them."""
    import plotly.graph_objects as go
    groups = list(table)
    keys = sorted({k for g in table.values() for k in g})
    fig = go.Figure()
    for key in keys:
        base, _, n = key.partition(' (')
        fig.add_trace(go.Bar(x=[g.replace('\n', ' ') for g in groups],
                             y=[table[g].get(key, 0.0) for g in groups],
                             name=LABELS.get(base, base) + (f' ({n}' if n else ''),
                             marker_color=_css(_colour(key)),
                             opacity=1.0 if not n or n.startswith('1') else 0.6))
    fig.update_layout(title=title, yaxis_title=ylabel, barmode='group', **_LAYOUT)
    return fig


def normalised_rmse(metrics: list[dict]):
    """Return Fig. 10: per scenario, position and rotation RMSE over the largest of the runs.

    :param metrics: the runs' metrics.
    :return: the plotly figure.
    """
    table, keys = {}, _run_keys(metrics)
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for key in ('pos_rmse', 'rot_rmse'):
            table[f'{scen}\n{key[:3]}'] = normalise(
                {k: m[key] for k, m in zip(keys, metrics) if m['scenario'] == scen})
    return _bars(table, 'normalised RMSE', 'Fig. 10: end-effector normalised RMSE')


def normalised_variation(metrics: list[dict]):
    """Return Fig. 11: the total variation of each input, normalised across the runs.

    :param metrics: the runs' metrics.
    :return: the plotly figure.
    """
    table, keys = {}, _run_keys(metrics)
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        for name in INPUT_NAMES:
            table[f'{scen}\n{name}'] = normalise(
                {k: m['variation'][name] for k, m in zip(keys, metrics)
                 if m['scenario'] == scen})
    return _bars(table, 'normalised variation', 'Fig. 11: normalised force and torque variation')


def paper_figures(runs, metrics: list[dict]) -> list[tuple[str, object]]:
    """The interactive Figs. 5-11 of a set of runs, in the order of the PNG ones.

    :param runs: RunData of each run (uam_tools.runs), any scenarios and controllers.
    :param metrics: one metrics dict per run (scenario, controller, pos_rmse, rot_rmse,
        variation), as uam_tools.plots.normalised_rmse takes them.
    :return: (name, plotly Figure) pairs; names as the PNG files' stems.
    """
    by_scen: dict[str, list] = {}
    for r in runs:
        by_scen.setdefault(r.scenario, []).append(r)
    fig_no = {'nominal': 6, 'uav_force_x': 8, 'tip_mass': 9}
    out = []
    for scen, rs in by_scen.items():
        n = fig_no.get(scen)
        out.append((f'{"fig%d_" % n if n else ""}errors_{scen}', errors_vs_time(rs, n)))
        if scen == 'nominal' or len(by_scen) == 1:
            out.append((f'fig5_trajectory_{scen}', trajectory_3d(rs)))
            out.append((f'fig7_inputs_{scen}', inputs_vs_time(rs)))
    out.append(('fig10_normalised_rmse', normalised_rmse(metrics)))
    out.append(('fig11_normalised_variation', normalised_variation(metrics)))
    return out


def figure_div(fig, div_id: str) -> str:
    """Return the HTML of one figure (a div and the script that draws it), without plotly.js.

    :param fig: the plotly figure.
    :param div_id: the div's id.
    :return: the HTML.
    """
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                       config={'displaylogo': False, 'responsive': True})


def plotly_script() -> str:
    """plotly.js as bundled with the plotly package (no network), for one <script>."""
    from plotly.offline import get_plotlyjs
    return get_plotlyjs()


def _css(colour) -> str | None:
    """A matplotlib colour name as CSS rgb()."""
    if colour is None:
        return None
    from matplotlib.colors import to_rgb
    r, g, b = (int(round(255 * c)) for c in to_rgb(colour))
    return f'rgb({r},{g},{b})'
