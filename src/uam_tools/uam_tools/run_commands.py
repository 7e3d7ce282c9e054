"""`uam run` and `uam paper` on the node graph: their options and what they print."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Iterable

from uam_runtime.interfaces import SIM

from .argtypes import positive
from .graph import run_graph
from .processes import DEFAULT_CONFIG, GraphError, GraphInterrupted, Signals


def add_run_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of `uam run`: those of `uam batch` plus the graph's own."""
    parser.add_argument('--scenario', default='nominal',
                        help='scenario file in config/scenarios (default: nominal)')
    parser.add_argument('--controller', default='stwca',
                        help='controller file in config/controllers (default: stwca)')
    _common_arguments(parser)
    parser.add_argument('--json', action='store_true',
                        help='print the metrics as one JSON object')
    parser.add_argument('--out', default=None, metavar='CSV',
                        help='time-series CSV (default runs/graph-<scenario>-<controller>.csv)')
    parser.add_argument('--record', default=None, metavar='FILE.mcap',
                        help='the MCAP file of the run (default: a new file under runs/)')
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    return parser

def default_bag(scenario: str, controller: str) -> Path:
    """runs/<scenario>-<controller>-<UTC time>.mcap, never an existing file."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    path = Path('runs') / f'{scenario}-{controller}-{stamp}.mcap'
    n = 1
    while path.exists():
        n += 1
        path = Path('runs') / f'{scenario}-{controller}-{stamp}-{n}.mcap'
    return path

def _common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--config', default=None, metavar='DIR',
                        help='config folder (default: the checkout\'s config/)')
    parser.add_argument('--duration', type=positive, default=None,
                        help='simulated seconds (default: scenario.duration)')
    parser.add_argument('--plant', choices=('multibody', 'paper'), default=None,
                        help='override the plant')
    parser.add_argument('--params-file', action='append', default=[], metavar='YAML',
                        help='extra parameter file applied last, for every node (repeatable)')
    parser.add_argument('--realtime', action='store_true',
                        help='real-time mode: the plant paced on the wall clock, latest '
                             'commands held (default: lockstep, deterministic)')
    parser.add_argument('--rtf', type=positive, default=None, metavar='X',
                        help='real-time mode: target real-time factor (default 1.0)')
    parser.add_argument('--command-timeout', type=positive, default=None, metavar='S',
                        help="lockstep: wall seconds to wait for a tick's commands (default 10)")
    parser.add_argument('--trace', default=None, metavar='FILE.npz',
                        help='keep the trajectory the plant integrated in this file')
    parser.add_argument('--log-dir', default=None, metavar='DIR',
                        help='keep the node logs here (default: a temporary folder, removed '
                             'after a successful run)')
    parser.add_argument('--isolated', action='store_true',
                        help='one process per node (default: the four nodes composed in one '
                             'uam_container process, messages between them by direct call)')
    parser.add_argument('--no-progress', action='store_true', help='no progress on stderr')

def _run_kwargs(args) -> dict:
    sim = {}
    if getattr(args, 'rtf', None) is not None:
        sim['real_time_factor'] = float(args.rtf)
    if getattr(args, 'command_timeout', None) is not None:
        sim['command_timeout'] = float(args.command_timeout)
    return dict(duration=args.duration, lockstep=not getattr(args, 'realtime', False),
                extra_params=list(getattr(args, 'params_file', None) or []) or None,
                progress=not getattr(args, 'no_progress', False), node_params={SIM: sim},
                plant=getattr(args, 'plant', None), isolated=getattr(args, 'isolated', False))

def _config_dir(args) -> Path:
    if getattr(args, 'config', None):
        return Path(args.config)
    for d in (Path.cwd(), *Path.cwd().parents):
        if (d / 'config' / 'uam.yaml').is_file():
            return d / 'config'
    return DEFAULT_CONFIG

def _fail(exc: GraphError) -> int:
    where = f' (logs: {exc.log_dir})' if exc.log_dir else ''
    print(f'uam run: {exc}{where}', file=sys.stderr)
    return exc.code

def main_run(args: argparse.Namespace) -> int:
    """`uam run`: exit 0 on success, 1 if a node failed, 2 on bad input, 130 on Ctrl-C."""
    out = getattr(args, 'out', None) or (Path('runs') /
                                         f'graph-{args.scenario}-{args.controller}.csv')
    if getattr(args, 'record', None) and getattr(args, 'no_record', False):
        print('uam run: --record and --no-record contradict each other', file=sys.stderr)
        return 2
    if getattr(args, 'rtf', None) is not None and not getattr(args, 'realtime', False):
        print('uam run: --rtf applies to --realtime runs only', file=sys.stderr)
        return 2
    record = None
    if not getattr(args, 'no_record', False):
        record = Path(args.record) if getattr(args, 'record', None) else default_bag(
            args.scenario, args.controller)
    if record is not None and record.exists():
        print(f'uam run: {record}: file exists; refusing to overwrite it', file=sys.stderr)
        return 2
    try:
        with Signals():
            run_graph(_config_dir(args), args.scenario, args.controller,
                      json_out=bool(getattr(args, 'json', False)),
                      trace_file=getattr(args, 'trace', None),
                      log_dir=getattr(args, 'log_dir', None), csv_out=out, record=record,
                      **_run_kwargs(args))
    except (GraphInterrupted, KeyboardInterrupt):
        print('uam run: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    except GraphError as exc:
        return _fail(exc)
    return 0

def main_paper(args: argparse.Namespace) -> int:
    """`uam paper` on the node graph: the 3 scenarios x 2 controllers, each a recorded
    `uam run`. The table, metrics.json and figures are made from the six MCAP files by the
    offline analysis (as `uam analyze` / `uam plot` would), beside each run's CSV."""
    from .analysis import AnalysisError, read_run
    from .bag import BagError
    from .paper import CONTROLLERS, SCENARIOS, write_paper_outputs
    from .runs import write_csv

    out = Path(getattr(args, 'out', None) or 'out/paper')
    out.mkdir(parents=True, exist_ok=True)
    runs, metrics = [], []
    start = time.monotonic()
    kwargs = _run_kwargs(args)
    try:
        with Signals():
            for scen in SCENARIOS:
                for ctrl in CONTROLLERS:
                    if kwargs['progress']:
                        print(f'uam paper: {scen}/{ctrl} on the node graph', file=sys.stderr)
                    keep: dict = {}
                    bag_path = out / f'{scen}-{ctrl}.mcap'
                    m = run_graph(_config_dir(args), scen, ctrl, json_out=None,
                                  keep_run=keep, record=bag_path, **kwargs)
                    write_csv(keep['run'], out / f'{scen}-{ctrl}.csv')
                    run = read_run(bag_path)
                    runs.append(run)
                    # metrics from the file; timing and recording counts from the run
                    mm = run.metrics()
                    mm.update({k: m[k] for k in ('plant', 'wall_time', 'steps_per_second',
                                                 'real_time_factor', 'bag', 'recorded',
                                                 'published') if k in m})
                    metrics.append(mm)
    except (GraphInterrupted, KeyboardInterrupt):
        print('uam paper: interrupted; all nodes stopped', file=sys.stderr)
        return 130
    except GraphError as exc:
        return _fail(exc)
    except (AnalysisError, BagError) as exc:
        print(f'uam paper: {exc}', file=sys.stderr)
        return 1
    write_paper_outputs(runs, metrics, out, f'table, six bags and time series in {out}/ '
                        f'(node graph, {time.monotonic() - start:.1f} s)')
    return 0

def main(argv: Iterable[str] | None = None) -> int:
    """Stand-alone entry (python -m uam_tools.run_commands ...), the same as `uam run`."""
    parser = add_run_arguments(argparse.ArgumentParser(
        prog='uam run', description='Run the ROS 2 node graph (four processes) once.'))
    return main_run(parser.parse_args(None if argv is None else list(argv)))


if __name__ == '__main__':
    raise SystemExit(main())
