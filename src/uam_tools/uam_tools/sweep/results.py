"""DIR/results.csv of a sweep: one row per finished run, written as runs finish.

Each row goes to the file in one ``write`` on a descriptor opened with O_APPEND, then
fsync: a signal, a killed process or a lost node leaves every finished row whole. A torn
last line (a power cut mid-write) is dropped when the file is read. ``--resume`` keeps the
``ok`` and ``diverged`` rows, rewrites the file without the others (write a temporary
file, then rename), and runs what is missing.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

from .worker import METRICS

RESULTS = 'results.csv'
DESCRIPTION = 'sweep.json'
FINISHED = ('ok', 'diverged')  # statuses that --resume keeps


class ResultsError(ValueError):
    """An output folder that does not fit this sweep: one line."""


def columns(axis_names: list[str]) -> list[str]:
    """Return the header of results.csv for a sweep with these axes.

    :param axis_names: the axes' keys, in the spec's order.
    :return: the columns.
    """
    return (['sweep_id', 'run_id', 'scenario', 'controller', 'seed', 'repeat', 'sample',
             *axis_names, *METRICS, 'run_wall_time', 'status', 'reason'])


def _line(header: list[str], row: dict) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator='\n').writerow(
        ['' if row.get(k) is None else _cell(row.get(k)) for k in header])
    return buf.getvalue()


def _cell(v):
    if isinstance(v, float):
        return repr(v)  # every digit: a row read back is the value written
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return v


def read_rows(path: Path) -> tuple[list[str], list[dict]]:
    """Return the header and rows of a results file.

    A last line without its newline (a torn write) is left out.

    :param path: results.csv.
    :return: (header, rows as {column: text}).
    :raises OSError: if it cannot be read.
    """
    text = path.read_text()
    if text and not text.endswith('\n'):
        text = text[:text.rfind('\n') + 1]
    reader = csv.reader(io.StringIO(text))
    header = next(reader, [])
    return header, [dict(zip(header, r)) for r in reader if len(r) == len(header)]


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f'.{path.name}.tmp')
    with open(tmp, 'w') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class ResultsWriter:
    """Appends whole rows to results.csv with flush and fsync."""

    def __init__(self, path: Path, header: list[str]):
        self.path, self.header = path, header
        new = not path.exists() or path.stat().st_size == 0
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if new:
            self._write(_line(header, dict(zip(header, header))))

    def _write(self, text: str) -> None:
        data = text.encode()
        while data:
            n = os.write(self.fd, data)
            data = data[n:]
        os.fsync(self.fd)

    def write(self, row: dict) -> None:
        """Append one row.

        :param row: {column: value}; missing columns are left empty.
        """
        self._write(_line(self.header, row))

    def close(self) -> None:
        """Close the results file (every row written is flushed)."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def prepare(out: Path, sweep, header: list[str], resume: bool) -> set[str]:
    """Make `out` ready for `sweep` and return the run ids already finished (resume).

    Without ``resume``, a folder that already holds results is refused; with it, the results
    must be of the same sweep (same id and columns).

    :param out: the sweep's folder.
    :param sweep: the sweep (uam_tools.sweep.spec.Sweep).
    :param header: the results' columns (:func:`columns`).
    :param resume: go on with the results there.
    :return: the run ids finished (empty without ``resume``).
    :raises ResultsError: one line, when refused.
    """
    out.mkdir(parents=True, exist_ok=True)
    res = out / RESULTS
    done: set[str] = set()
    if res.exists() and res.stat().st_size > 0:
        if not resume:
            raise ResultsError(f'{res}: exists (--resume completes it; or choose another --out)')
        old_header, rows = read_rows(res)
        if old_header != header:
            raise ResultsError(f'{res}: its columns are not those of {sweep.path} '
                               f'(another sweep: choose another --out)')
        ids = {r['sweep_id'] for r in rows}
        if ids - {sweep.sweep_id}:
            raise ResultsError(f'{res}: holds sweep {", ".join(sorted(ids))}, {sweep.path} is '
                               f'sweep {sweep.sweep_id} (the spec changed: choose another --out)')
        keep, text = [], _line(header, dict(zip(header, header)))
        for r in rows:
            if r['status'] in FINISHED and r['run_id'] not in done:
                done.add(r['run_id'])
                keep.append(r)
                text += _line(header, r)
        if len(keep) != len(rows) or res.read_text() != text:
            _atomic_write(res, text)  # without failed, repeated or torn rows
    elif resume and not res.exists():
        raise ResultsError(f'{res}: nothing to resume (no results file)')
    _atomic_write(out / DESCRIPTION, json.dumps(sweep.describe(), indent=1) + '\n')
    return done


def row_of(sweep, run, outcome: dict) -> dict:
    """Return the results row of `run` from the worker's outcome.

    :param sweep: the sweep; ``run`` the run.
    :param outcome: what :func:`uam_tools.sweep.worker.run_one` returned.
    :return: {column: value}.
    """
    row = {'sweep_id': sweep.sweep_id, 'run_id': run.run_id, 'scenario': run.scenario,
           'controller': run.controller, 'seed': run.seed, 'repeat': run.repeat,
           'sample': run.sample, **run.values}
    row.update(outcome)
    return row
