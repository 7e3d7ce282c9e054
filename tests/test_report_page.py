"""out/paper/index.html: one self-contained page with the table, figures, animations, links."""

import base64
import json
from html.parser import HTMLParser

import numpy as np
import pytest
from PIL import Image

from test_urdf import uam_command


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.links, self.rows, self.refs = [], [], [], []
        self._row = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ('src', 'href'):
            if key in a:
                self.refs.append(a[key])
        if tag == 'img':
            self.imgs.append(a['src'])
        elif tag == 'a':
            self.links.append(a['href'])
        elif tag == 'tr':
            self._row = []

    def handle_endtag(self, tag):
        if tag == 'tr':
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._row is not None and data.strip():
            self._row.append(data.strip())


@pytest.fixture(scope='module')
def paper(tmp_path_factory):
    """One `uam paper --batch --duration 0.3`, for both tests (each changes a copy)."""
    out = tmp_path_factory.mktemp('report') / 'paper'
    r = uam_command('paper', '--batch', '--duration', '0.3', '--out', str(out), '--no-progress')
    return out, r


def _copy(paper, tmp_path):
    """The paper's folder copied to ``tmp_path`` (its path returned)."""
    import shutil
    src, r = paper
    assert r.returncode == 0, r.stderr
    out = tmp_path / 'paper'
    shutil.copytree(src, out)
    return out


def test_uam_paper_writes_a_self_contained_page(paper, tmp_path):
    out = _copy(paper, tmp_path)
    page_file = out / 'index.html'
    assert f'the page: {paper[0] / "index.html"}' in paper[1].stdout  # where it wrote it
    metrics = json.loads((out / 'metrics.json').read_text())
    from uam_tools.paper import ANIMATION_FPS, ANIMATION_SPEED, PAPER_RMSE
    # one animation per run, of the expected frame count (0.3 s at 4 fps and 3x: one)
    gifs = sorted(out.glob('*.gif'))
    assert [g.name for g in gifs] == sorted(f'{m["scenario"]}-{m["controller"]}.gif'
                                            for m in metrics)
    for g in gifs:
        assert Image.open(g).n_frames == int(0.3 * ANIMATION_FPS / ANIMATION_SPEED) + 1
    # the page uam paper wrote: the interactive figures (Figs. 6, 8, 9 of each scenario,
    # 5 and 7 of the nominal one, 10, 11) drawn by the plotly.js inlined once, no network
    text = page_file.read_text(encoding='utf-8')
    assert text.count('<div class="plot">') == len({m['scenario'] for m in metrics}) + 4
    assert text.count('Plotly.newPlot(') == text.count('<div class="plot">')
    assert text.count('plotly.js v') == 1 and '<script src' not in text
    # an animation put into the folder (as `uam animate -o out/x.gif` would) is embedded
    frames = [Image.fromarray(np.full((8, 8, 3), v, np.uint8)) for v in (0, 255)]
    frames[0].save(out / 'nominal-stwca.gif', save_all=True, append_images=frames[1:])
    from uam_tools.report_page import write_report
    pngs = sorted(out.glob('*.png'))
    write_report(out, metrics, PAPER_RMSE, pngs)
    page = _Page()
    page.feed(page_file.read_text(encoding='utf-8'))
    # self-contained: every image is a data: URI of the file's own bytes; no other source
    assert len(page.imgs) == len(pngs) + len(gifs) and len(pngs) >= 7
    embedded = [base64.b64decode(src.split(',', 1)[1]) for src in page.imgs]
    assert embedded[:len(pngs)] == [f.read_bytes() for f in pngs]
    assert embedded[len(pngs):] == [g.read_bytes() for g in gifs]
    assert (out / 'nominal-stwca.gif').read_bytes() in embedded
    assert all(ref.startswith('data:') or '/' not in ref and ':' not in ref for ref in page.refs)
    # the links are the folder's files, relative
    assert {'metrics.json', 'rmse_table.txt'} <= set(page.links)
    assert {f.name for f in out.glob('*.csv')} <= set(page.links) and len(page.links) >= 8
    assert all((out / name).is_file() for name in page.links)
    # the table: ours beside the paper's, one row per run
    rows = {(row[0], row[1]): row[2:] for row in page.rows if len(row) == 6}
    ours = {(row[0], row[1]): row[2:] for row in page.rows if len(row) == 4}
    for m in metrics:
        if (m['scenario'], m['controller']) not in PAPER_RMSE:  # ours: paper cells empty
            assert ours[m['scenario'], m['controller']] == [
                f"{m['pos_rmse']:.4f}", f"{m['rot_rmse']:.3g}"]
            continue
        ours_pos, paper_pos, ours_rot, paper_rot = rows[m['scenario'], m['controller']]
        assert float(ours_pos) == round(m['pos_rmse'], 4)
        assert float(ours_rot) == float(f"{m['rot_rmse']:.3g}")
        assert (float(paper_pos), float(paper_rot)) == tuple(
            float(f'{x:{fmt}}') for x, fmt in zip(PAPER_RMSE[m['scenario'], m['controller']],
                                                  ('.4f', '.3g')))
    variation = {(row[0], row[1]): row[2:] for row in page.rows if len(row) == 8}
    assert variation.pop(('scenario', 'controller')) == ['U1', 'U2', 'U3', 'U4', 'tau1', 'tau2']
    assert variation == {(m['scenario'], m['controller']): [
        format(m['variation'][n], '.4g') for n in ('U1', 'U2', 'U3', 'U4', 'tau1', 'tau2')]
        for m in metrics}


def _chromium():
    """Debian's chromium (scripts/test.sh installs it where it can; docs/visualization.md)."""
    import shutil
    exe = shutil.which('chromium')
    assert exe is not None, ("this test needs Debian's chromium: scripts/test.sh installs it "
                             "as root, or apt-get install chromium")
    return exe


# Chromium's own notes on the software WebGL it falls back to here (no GPU; the 3D plot of
# Fig. 5 is WebGL) reach the console as if the page had logged them: performance notes of
# the browser, not errors of the page.
BROWSER_NOTES = ('Automatic fallback to software WebGL', 'GL Driver Message',
                 'Canvas2D: Multiple readback operations using getImageData')


def _shoot(exe, page, png, size='1200,2400'):
    """Load `page` in headless Chromium, save a screenshot, and return its console lines.

    Load `page` in headless Chromium, save a screenshot; the page's console lines
    (Chromium's BROWSER_NOTES left out).
    """
    import subprocess
    r = subprocess.run([exe, '--headless=new', '--no-sandbox', '--disable-gpu',
                        '--enable-unsafe-swiftshader', '--enable-logging=stderr', '--v=0',
                        f'--window-size={size}', f'--screenshot={png}', page.as_uri()],
                       capture_output=True, text=True, timeout=180, cwd=png.parent)
    assert r.returncode == 0 and png.is_file(), r.stderr[-2000:]
    return [line for line in r.stderr.splitlines()
            if ':CONSOLE' in line and not any(note in line for note in BROWSER_NOTES)]


def test_the_page_renders_in_headless_chromium(paper, tmp_path):
    exe = _chromium()
    # the console check can fail: a page that logs an error is caught
    bad = tmp_path / 'bad.html'
    bad.write_text('<!DOCTYPE html><p>x</p><script>console.error("broken page")</script>')
    assert any('broken page' in line for line in _shoot(exe, bad, tmp_path / 'bad.png', '400,300'))
    out = _copy(paper, tmp_path)
    shot = out / 'index-screenshot.png'
    assert _shoot(exe, out / 'index.html', shot) == []  # no console message at all
    # the plots are drawn: the controllers' colours (STWCA green, PID goldenrod) are on
    # screen, which neither a table nor a broken image has
    rgb = np.asarray(Image.open(shot).convert('RGB')).astype(int)
    assert rgb.shape[:2] == (2400, 1200)

    def near(colour):
        return int((np.abs(rgb - np.array(colour)).sum(axis=2) < 40).sum())
    assert near((0x2c, 0xa0, 0x2c)) > 500 and near((0xda, 0xa5, 0x20)) > 500
    # the interactive figures (further down) are drawn by the inlined plotly.js: the page's
    # table and those figures alone have the colours; without plotly.js they do not, and
    # the console says why
    full = (out / 'index.html').read_text()
    head, rest = full.split('<h2>Figures</h2>')
    plots = rest[rest.index('<h2>Interactive figures</h2>'):]
    (out / 'interactive.html').write_text(head + plots)
    assert _shoot(exe, out / 'interactive.html', tmp_path / 'interactive.png') == []
    rgb = np.asarray(Image.open(tmp_path / 'interactive.png').convert('RGB')).astype(int)
    assert near((0x2c, 0xa0, 0x2c)) > 500 and near((0xda, 0xa5, 0x20)) > 500
    (out / 'no-plotly.html').write_text(head + '<h2>Interactive figures</h2>'
                                        + plots[plots.index('<div class="plot">'):])
    lines = _shoot(exe, out / 'no-plotly.html', tmp_path / 'no-plotly.png')
    assert any('Plotly is not defined' in line for line in lines), lines
    rgb = np.asarray(Image.open(tmp_path / 'no-plotly.png').convert('RGB')).astype(int)
    assert near((0x2c, 0xa0, 0x2c)) < 50
    # without the figures the same colours are absent
    (out / 'index.html').write_text(
        (out / 'index.html').read_text().split('<h2>Figures</h2>')[0] + '</body></html>')
    _shoot(exe, out / 'index.html', tmp_path / 'tables.png')
    rgb = np.asarray(Image.open(tmp_path / 'tables.png').convert('RGB')).astype(int)
    assert near((0x2c, 0xa0, 0x2c)) < 50
