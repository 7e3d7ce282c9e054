"""The figures of a sweep folder.

Figures of a sweep folder (matplotlib, Agg): a metric against each swept value per
controller, the median of the ``ok`` runs with their 10-90 % band (over seeds, random draws
and the other axes), the values where runs diverged marked with an x of the controller's
colour at the top; and for a two-axis grid a heat map of the median per controller,
diverged cells crossed.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from .results import DESCRIPTION, RESULTS, read_rows
from .worker import METRICS, NUMERIC_METRICS

BINS = 8  # bins of a random axis


class PlotError(ValueError):
    """A folder without a sweep's results, or an unknown metric: one line."""


def _num(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _positions(values: list[str]) -> tuple[dict, list | None]:
    """Return the x of each distinct value: the number itself, else its rank (and tick labels)."""
    def order(v):
        try:
            arr = [float(x) for x in json.loads(v)]  # an array value: by its elements
        except (TypeError, ValueError):
            arr = []
        return (math.isnan(_num(v)), _num(v), arr, v)
    uniq = sorted(set(values), key=order)
    if all(not math.isnan(_num(v)) for v in uniq):
        return {v: _num(v) for v in uniq}, None
    return {v: float(i) for i, v in enumerate(uniq)}, uniq


def _series(rows, describe: dict) -> list[tuple[str, str]]:
    pairs = sorted({(r['scenario'], r['controller']) for r in rows})
    return pairs if pairs else [(s, c) for s in describe['scenarios']
                                for c in describe['controllers']]


def _label(scen: str, ctrl: str, many_scenarios: bool) -> str:
    return f'{scen}/{ctrl}' if many_scenarios else ctrl


def _line_figure(plt, rows, axis: dict, metric: str, describe: dict, path: Path) -> Path:
    from matplotlib.transforms import blended_transform_factory
    name = axis['name']
    xs, ticks = _positions([r[name] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    top = blended_transform_factory(ax.transData, ax.transAxes)
    many = len(describe['scenarios']) > 1
    for i, (scen, ctrl) in enumerate(_series(rows, describe)):
        color = f'C{i}'
        mine = [r for r in rows if r['scenario'] == scen and r['controller'] == ctrl]
        ok = [(xs[r[name]], _num(r[metric])) for r in mine if r['status'] == 'ok']
        ok = [(x, y) for x, y in ok if math.isfinite(y)]
        groups = defaultdict(list)
        if axis['kind'] == 'grid' or len(ok) < 2 * BINS:
            for x, y in ok:
                groups[x].append(y)
        else:  # random draws: quantile bins, each at the median of its x
            if ok:
                edges = np.quantile([x for x, _ in ok], np.linspace(0, 1, BINS + 1))
                idx = np.clip(np.searchsorted(edges, [x for x, _ in ok], 'right') - 1, 0, BINS - 1)
                members = defaultdict(list)
                for (x, y), b in zip(ok, idx):
                    members[b].append((x, y))
                for m in members.values():
                    groups[float(np.median([x for x, _ in m]))] = [y for _, y in m]
            ax.scatter([x for x, _ in ok], [y for _, y in ok], s=6, color=color, alpha=0.3)
        gx = sorted(groups)
        if gx:
            q = np.array([np.percentile(groups[x], (10, 50, 90)) for x in gx])
            ax.fill_between(gx, q[:, 0], q[:, 2], color=color, alpha=0.2, linewidth=0)
            ax.plot(gx, q[:, 1], '-o', color=color, markersize=3,
                    label=f'{_label(scen, ctrl, many)} median, 10-90 %')
        bad = sorted({xs[r[name]] for r in mine if r['status'] == 'diverged'})
        if bad:
            ax.plot(bad, [0.96 - 0.04 * i] * len(bad), 'x', color=color, markersize=8,
                    markeredgewidth=2, transform=top, clip_on=False,
                    label=f'{_label(scen, ctrl, many)} diverged (x at the top)')
    lo, hi = ax.dataLim.y0, ax.dataLim.y1
    if lo > 0 and hi / lo > 30:  # controllers orders of magnitude apart: see both
        ax.set_yscale('log')
    if ticks is not None:
        ax.set_xticks(range(len(ticks)), ticks, rotation=20, fontsize=7)
    ax.set_xlabel(f'{name} ({axis["kind"]})')
    ax.set_ylabel(metric)
    ax.set_title(f'sweep {describe["sweep_id"]}: {metric} against {name}', fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _heatmap(plt, rows, a1: str, a2: str, metric: str, describe: dict, path: Path) -> Path:
    x1, t1 = _positions([r[a1] for r in rows])
    x2, t2 = _positions([r[a2] for r in rows])
    k1, k2 = sorted(x1, key=x1.get), sorted(x2, key=x2.get)
    series = _series(rows, describe)
    fig, axes = plt.subplots(1, len(series), figsize=(4.6 * len(series), 4.0), squeeze=False)
    many = len(describe['scenarios']) > 1
    for ax, (scen, ctrl) in zip(axes[0], series):
        cells = defaultdict(list)
        crossed = set()
        for r in rows:
            if r['scenario'] != scen or r['controller'] != ctrl:
                continue
            key = (k2.index(r[a2]), k1.index(r[a1]))
            if r['status'] == 'ok' and math.isfinite(_num(r[metric])):
                cells[key].append(_num(r[metric]))
            elif r['status'] == 'diverged':
                crossed.add(key)
        grid = np.full((len(k2), len(k1)), np.nan)
        for key, ys in cells.items():
            grid[key] = float(np.median(ys))
        im = ax.imshow(grid, origin='lower', aspect='auto', cmap='viridis')
        for (i, j) in crossed:
            ax.plot(j, i, 'x', color='red', markersize=12, markeredgewidth=2)
        ax.set_xticks(range(len(k1)), k1, rotation=30, fontsize=7)
        ax.set_yticks(range(len(k2)), k2, fontsize=7)
        ax.set_xlabel(a1)
        ax.set_ylabel(a2)
        ax.set_title(f'{_label(scen, ctrl, many)}: median {metric} (x: diverged)', fontsize=8)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _safe(name: str) -> str:
    return ''.join(c if c.isalnum() or c in '._-' else '_' for c in name)


def plot_sweep(out: str | Path, metric: str | None = None) -> list[Path]:
    """Draw the figures of the sweep folder `out` into out/figures/.

    :param out: the sweep's folder.
    :param metric: the metric drawn (default: the spec's, else pos_rmse): a numeric one.
    :return: the figures' paths.
    :raises PlotError: for a folder without results, an unknown metric or a text column
        (the message lists the numeric metrics).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = Path(out)
    try:
        describe = json.loads((out / DESCRIPTION).read_text())
        _, rows = read_rows(out / RESULTS)
    except (OSError, ValueError) as exc:
        why = getattr(exc, 'strerror', None) or exc
        raise PlotError(f'{out}: not a sweep folder ({why})') from None
    metric = metric or describe.get('metric', 'pos_rmse')
    if metric in METRICS and metric not in NUMERIC_METRICS:  # a column of names
        raise PlotError(f'--metric {metric}: not a number (a text column); the numeric '
                        f'metrics are {", ".join(NUMERIC_METRICS)}')
    if metric not in NUMERIC_METRICS:
        raise PlotError(f'--metric {metric}: not one of {", ".join(NUMERIC_METRICS)}')
    if not rows:
        raise PlotError(f'{out / RESULTS}: no finished runs to plot')
    figures = out / 'figures'
    figures.mkdir(exist_ok=True)
    files = []
    for axis in describe['axes']:
        files.append(_line_figure(plt, rows, axis, metric, describe,
                                  figures / f'{_safe(metric)}-vs-{_safe(axis["name"])}.png'))
    grid = [a['name'] for a in describe['axes'] if a['kind'] == 'grid']
    if len(grid) == 2:
        files.append(_heatmap(plt, rows, grid[0], grid[1], metric, describe,
                              figures / f'{_safe(metric)}-heatmap.png'))
    return files
