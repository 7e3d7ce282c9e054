"""out/paper/index.html: one self-contained page with the table, figures, animations, links."""

import base64
import json
from html.parser import HTMLParser

import numpy as np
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


def test_uam_paper_writes_a_self_contained_page(tmp_path):
    out = tmp_path / 'paper'
    r = uam_command('paper', '--batch', '--duration', '0.3', '--out', str(out), '--no-progress')
    assert r.returncode == 0, r.stderr
    page_file = out / 'index.html'
    assert f'the page: {page_file}' in r.stdout
    metrics = json.loads((out / 'metrics.json').read_text())
    # an animation put into the folder (as `uam animate -o out/x.gif` would) is embedded
    frames = [Image.fromarray(np.full((8, 8, 3), v, np.uint8)) for v in (0, 255)]
    frames[0].save(out / 'nominal-stwca.gif', save_all=True, append_images=frames[1:])
    from uam_tools.paper import PAPER_RMSE
    from uam_tools.report_page import write_report
    pngs = sorted(out.glob('*.png'))
    write_report(out, metrics, PAPER_RMSE, pngs)
    page = _Page()
    page.feed(page_file.read_text(encoding='utf-8'))
    # self-contained: every image is a data: URI of the file's own bytes; no other source
    assert len(page.imgs) == len(pngs) + 1 and len(pngs) >= 7
    embedded = [base64.b64decode(src.split(',', 1)[1]) for src in page.imgs]
    assert embedded[:-1] == [f.read_bytes() for f in pngs]
    assert embedded[-1] == (out / 'nominal-stwca.gif').read_bytes()
    assert all(ref.startswith('data:') or '/' not in ref and ':' not in ref for ref in page.refs)
    # the links are the folder's files, relative
    assert {'metrics.json', 'rmse_table.txt'} <= set(page.links)
    assert {f.name for f in out.glob('*.csv')} <= set(page.links) and len(page.links) >= 8
    assert all((out / name).is_file() for name in page.links)
    # the table: ours beside the paper's, one row per run
    rows = {(row[0], row[1]): row[2:] for row in page.rows if len(row) == 6}
    for m in metrics:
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
