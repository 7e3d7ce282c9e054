"""`uam sweep SPEC.yaml --out DIR` and `uam sweep plot DIR`: the command line of sweeps."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from uam_core import debug

from ..argtypes import count, positive

USAGE = ('uam sweep SPEC.yaml --out DIR [--resume] [--dry-run] [--engine ADDRESS] '
         '[--workers N]\n       uam sweep plot DIR [--metric NAME]')


def add_sweep_parser(sub, config_locator) -> argparse.ArgumentParser:
    """Register `uam sweep` in the subparsers `sub`.

    :param sub: the subparsers of `uam`.
    :param config_locator: a function returning the default config folder (the
        checkout's config/).
    """
    sp = sub.add_parser('sweep', usage=USAGE,
                        help='parameter sweeps and Monte Carlo runs (docs/sweeps.md)')
    sp.add_argument('spec', metavar='SPEC.yaml', help='the sweep file (or "plot" and a DIR)')
    sp.add_argument('dir', nargs='?', metavar='DIR', help='with "plot": the sweep folder')
    sp.add_argument('--out', metavar='DIR', help='folder of results.csv and the figures')
    sp.add_argument('--resume', action='store_true',
                    help='run only what DIR/results.csv does not hold yet')
    sp.add_argument('--dry-run', action='store_true', help='list the runs, run nothing')
    sp.add_argument('--engine', metavar='ADDRESS',
                    help='a Dask scheduler (tcp://HOST:PORT; default: a local pool)')
    sp.add_argument('--workers', type=count, metavar='N',
                    help='local pool size (default: the cores of this machine)')
    sp.add_argument('--config', metavar='DIR', help="config folder (default: the checkout's)")
    sp.add_argument('--metric', help='metric of the figures (default: the spec\'s, pos_rmse)')
    sp.add_argument('--no-plot', action='store_true', help='no figures at the end')
    sp.add_argument('--no-progress', action='store_true', help='no progress on stderr')
    sp.add_argument('--timeout', type=positive, default=10.0, metavar='S',
                    help='seconds to wait for the Dask scheduler (default 10)')
    sp.set_defaults(func=main, config_locator=config_locator)
    return sp


def _error(msg: str) -> int:
    print(f'uam sweep: error: {msg}', file=sys.stderr)
    return 2


def main(args) -> int:
    """Run `uam sweep` (a sweep, or `uam sweep plot`).

    :param args: the parsed command line.
    :return: 0 done, 1 some run failed, 2 bad input (one line), 130 interrupted.
    """
    from .engines import EngineError
    from .plot import PlotError
    from .results import ResultsError
    from .spec import SpecError
    try:
        if args.spec == 'plot' and not Path('plot').is_file():
            if not args.dir:
                return _error('plot: which sweep folder? (uam sweep plot DIR)')
            return _plot(Path(args.dir), args.metric)
        if args.dir:
            return _error(f'unexpected argument {args.dir!r} ({USAGE.splitlines()[0]})')
        return _sweep(args)
    except (SpecError, ResultsError, EngineError, PlotError) as exc:
        debug.reraise(exc)
        return _error(str(exc))


def _plot(out: Path, metric: str | None) -> int:
    from .plot import plot_sweep
    for f in plot_sweep(out, metric):
        print(f)
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _listing(sweep) -> str:
    lines = [f'sweep {sweep.sweep_id}: {len(sweep.runs)} runs of {sweep.path}']
    for r in sweep.runs:
        vals = ' '.join(f'{k}={v}' for k, v in r.values.items())
        lines.append(f'{r.run_id} {r.scenario}/{r.controller} seed={r.seed} {vals}'.rstrip())
    return '\n'.join(lines)


def _sweep(args) -> int:
    from .engines import make_engine
    from .progress import SweepProgress
    from .results import RESULTS, ResultsWriter, columns, prepare, row_of
    from .spec import load_spec
    config = Path(args.config) if args.config else args.config_locator()
    sweep = load_spec(args.spec, config)
    if args.dry_run:
        print(_listing(sweep))
        return 0
    if not args.out:
        return _error('--out DIR is required (where results.csv goes)')
    out = Path(args.out)
    header = columns([a.name for a in sweep.axes])
    engine = make_engine(args.engine, args.workers, args.timeout)  # before DIR is touched
    try:
        done = prepare(out, sweep, header, args.resume)
    except BaseException:
        engine.close()
        raise
    todo = [r for r in sweep.runs if r.run_id not in done]
    progress = SweepProgress(len(sweep.runs), len(done), enabled=not args.no_progress)
    if not args.no_progress:
        print(f'uam sweep: {len(todo)} of {len(sweep.runs)} runs to do on '
              f'{engine.describe()}, results in {out / RESULTS}', file=sys.stderr)
    jobs = [{'sweep_id': sweep.sweep_id, 'run_id': r.run_id, 'params': r.params,
             'duration': sweep.duration, 'bound': sweep.divergence_bound} for r in todo]
    by_id = {r.run_id: r for r in todo}
    writer = ResultsWriter(out / RESULTS, header)
    previous = {s: signal.signal(s, _interrupt)
                for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    start = time.monotonic()
    try:
        for job, outcome in engine.run(jobs):
            row = row_of(sweep, by_id[job['run_id']], outcome)
            # a signal waits until the row is whole on disk
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
            try:
                writer.write(row)
            finally:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
            progress.update(row)
    except KeyboardInterrupt:
        progress.finish()
        engine.close()
        print(f'uam sweep: interrupted; {progress.done} of {len(sweep.runs)} runs in '
              f'{out / RESULTS} (--resume completes it)', file=sys.stderr)
        return 130
    finally:
        writer.close()
        for s, h in previous.items():
            signal.signal(s, h)
    progress.finish()
    engine.close()
    c = progress.counts
    print(f'uam sweep: {len(todo)} runs in {time.monotonic() - start:.1f} s '
          f'({c["ok"]} ok, {c["diverged"]} diverged, {c["failed"]} failed); '
          f'{len(sweep.runs)} rows in {out / RESULTS}')
    if not args.no_plot:
        _plot(out, args.metric)
    return 1 if c['failed'] else 0
