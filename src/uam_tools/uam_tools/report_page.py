"""`out/paper/index.html`: one self-contained page of a `uam paper` run.

The page holds the RMSE table beside the paper's (section IV), the input variations, the
figures `uam paper` wrote (embedded as data: URIs, so the page needs no other file and no
network), the animations in the folder (the GIFs `uam paper` and `uam animate` write,
embedded too), interactive versions of Figs. 5-11 (uam_tools.interactive: plotly, its
bundled JavaScript inlined once, no network) and relative links to the folder's bags, CSVs
and text outputs.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Iterable

from uam_core.metrics import INPUT_NAMES

PAGE = 'index.html'
_LINKED = ('*.mcap', '*.csv', 'rmse_table.txt', 'metrics.json')

_STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.name { text-align: left; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figure img { max-width: 34em; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
div.plot { border: 1px solid #ddd; margin: 0.5em 0; }
"""


def _num(x, fmt: str) -> str:
    return '' if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _data_uri(path: Path, mime: str) -> str:
    return f'data:{mime};base64,' + base64.b64encode(path.read_bytes()).decode('ascii')


def rmse_rows(metrics: list[dict], paper: dict) -> list[list[str]]:
    """Return the rows of the RMSE table, ours beside the paper's.

    :param metrics: one dict per run (scenario, controller, pos_rmse [m], rot_rmse [rad]).
    :param paper: {(scenario, controller): (position [m], rotation [rad])}, the paper's.
    :return: per run: scenario, controller, ours and the paper's position and rotation RMSE
        as text, the paper's cells empty where it gives none.
    """
    rows = []
    for m in metrics:
        pos, rot = paper.get((m['scenario'], m['controller']), (None, None))
        rows.append([m['scenario'], m['controller'], _num(m['pos_rmse'], '.4f'),
                     _num(pos, '.4f'), _num(m['rot_rmse'], '.3g'), _num(rot, '.3g')])
    return rows


def _table(head: list[str], rows: list[list[str]], names: int) -> str:
    out = ['<table>', '<tr>' + ''.join(f'<th>{html.escape(h)}</th>' for h in head) + '</tr>']
    for row in rows:
        cells = [f'<td class="name">{html.escape(c)}</td>' if i < names else
                 f'<td>{html.escape(c)}</td>' for i, c in enumerate(row)]
        out.append('<tr>' + ''.join(cells) + '</tr>')
    return '\n'.join(out + ['</table>'])


def render_page(metrics: list[dict], paper: dict, figures: Iterable[Path],
                animations: Iterable[Path], links: Iterable[Path], title: str,
                interactive: Iterable[str] = (), script: str = '') -> str:
    """Return the HTML text of the page.

    :param metrics: one dict per run (uam_core.metrics.summary plus scenario and controller).
    :param paper: the paper's RMSE as :func:`rmse_rows` takes it.
    :param figures: PNG files to embed; ``animations`` GIF files to embed.
    :param links: files to link to by name (relative to the page's folder).
    :param title: the heading.
    :param interactive: the HTML of each interactive figure
        (uam_tools.interactive.figure_div).
    :param script: the JavaScript they need (plotly.js), inlined once before them.
    :return: the page.
    :raises OSError: if a figure or animation cannot be read.
    """
    parts = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
             f'<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>',
             f'<h1>{html.escape(title)}</h1>', '<h2>End-effector RMSE, ours and the paper\'s</h2>',
             _table(['scenario', 'controller', 'pos RMSE [m]', 'paper', 'rot RMSE [rad]',
                     'paper'], rmse_rows(metrics, paper), 2),
             '<h2>Input variation (Fig. 11, not normalised)</h2>',
             _table(['scenario', 'controller', *INPUT_NAMES],
                    [[m['scenario'], m['controller'],
                      *(_num(m['variation'].get(n), '.4g') for n in INPUT_NAMES)]
                     for m in metrics], 2)]
    figures, animations = list(figures), list(animations)
    for heading, files, mime in (('Figures', figures, 'image/png'),
                                 ('Animations', animations, 'image/gif')):
        if not files:
            continue
        parts.append(f'<h2>{heading}</h2>')
        for f in files:
            name = html.escape(f.name)
            parts.append(f'<figure><img src="{_data_uri(f, mime)}" alt="{name}">'
                         f'<figcaption>{name}</figcaption></figure>')
    interactive = list(interactive)
    if interactive:
        parts.append('<h2>Interactive figures</h2>')
        parts.append('<p>Zoom and pan with the mouse, hover for values, click a legend '
                     'entry to hide a run (lines thinned to at most '
                     f'{_max_points()} points; the figures above keep every tick).</p>')
        if script:
            parts.append(f'<script>{script}</script>')
        parts += [f'<div class="plot">{div}</div>' for div in interactive]
    links = list(links)
    if links:
        parts.append('<h2>Files</h2><ul>')
        parts += [f'<li><a href="{html.escape(f.name)}">{html.escape(f.name)}</a> '
                  f'({f.stat().st_size / 1e6:.1f} MB)</li>' for f in links]
        parts.append('</ul>')
    parts.append('</body></html>')
    return '\n'.join(parts) + '\n'


def _max_points() -> int:
    from .interactive import MAX_POINTS
    return MAX_POINTS


def write_report(out: Path, metrics: list[dict], paper: dict, figures: Iterable[Path],
                 title: str = 'UAM SIL: the paper\'s experiment', runs=None) -> Path:
    """Write `out`/index.html for a `uam paper` folder.

    The RMSE table beside `paper`'s (see :func:`rmse_rows`), `figures` (PNG files) embedded,
    every `*.gif` of the folder embedded, interactive Figs. 5-11 of `runs`, its bags, CSVs,
    table and metrics linked (by name: the page stays right when the folder moves).

    :param out: the folder.
    :param metrics: one dict per run; ``paper`` the paper's RMSE.
    :param figures: PNG files to embed.
    :param title: the heading.
    :param runs: uam_tools.runs.RunData in the order of ``metrics`` (None: no interactive
        figures).
    :return: the page's path.
    :raises OSError: if the folder cannot be written or read.
    """
    out = Path(out)
    links = sorted({f for pattern in _LINKED for f in out.glob(pattern) if f.is_file()})
    divs, script = [], ''
    if runs:
        from . import interactive
        divs = [interactive.figure_div(fig, f'plot-{name}')
                for name, fig in interactive.paper_figures(runs, metrics)]
        script = interactive.plotly_script()
    page = render_page(metrics, paper, [Path(f) for f in figures], sorted(out.glob('*.gif')),
                       links, title, divs, script)
    path = out / PAGE
    path.write_text(page, encoding='utf-8')
    return path
