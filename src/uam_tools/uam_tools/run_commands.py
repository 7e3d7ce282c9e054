"""`uam run` and `uam paper` on the node graph: their options and what they print."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Iterable

from uam_core import debug
from uam_core import params as params_mod
from uam_runtime.interfaces import SIM

from .graph import run_graph
from .processes import DEFAULT_CONFIG, GraphError, GraphInterrupted, Signals
from .results import degraded_line
# the checks made before anything starts (also imported from here by cli.py and the tests)
from .argtypes import tcp_port
from .run_checks import (COMMAND_TIMEOUT, DURATION, REPLAY_RATE, RTF, check_new_file,  # noqa: F401
                         check_output_kind, check_port_free, check_ros_domain_id,
                         check_run_files)


def add_run_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `uam run` to ``parser``: those of `uam batch` and the graph's own.

    :param parser: the parser of `uam run`.
    :return: the same parser.
    """
    parser.add_argument('--scenario', default='nominal',
                        help='scenario file in config/scenarios (default: nominal)')
    parser.add_argument('--controller', default='stwca',
                        help='controller file in config/controllers (default: stwca)')
    parser.add_argument('--trajectory', default=None, metavar='NAME',
                        help='trajectory file in config/trajectories (default: the helix '
                        'of config/mission.yaml)')
    _common_arguments(parser)
    parser.add_argument('--json', action='store_true',
                        help='print the metrics as one JSON object')
    parser.add_argument('--out', default=None, metavar='CSV',
                        help='time-series CSV (default: beside the bag, FILE.csv; never an '
                             'existing file unless given)')
    parser.add_argument('--record', default=None, metavar='FILE.mcap',
                        help='the MCAP file of the run (default: a new file under runs/)')
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    parser.add_argument('--view', action='store_true',
                        help='a live Foxglove view of the run (a WebSocket server in the '
                             'recorder; prints the URL to open)')
    parser.add_argument('--view-port', type=tcp_port, default=8765,
                        metavar='P', help='the live view\'s port (default 8765; 0: any free)')
    parser.add_argument('--view-host', default='127.0.0.1', metavar='H',
                        help='the interface the live view listens on (default 127.0.0.1 '
                             'only)')
    return parser


def default_bag(scenario: str, controller: str, suffix: str = '.mcap',
                prefix: str = '') -> Path:
    """Return a new file name under runs/ for a run of `uam run`.

    runs/<prefix><scenario>-<controller>-<UTC time><suffix>, never an existing file (nor one
    whose .mcap or .csv sibling exists: a run's bag and time series share a name).

    :param scenario: the scenario's name; ``controller`` the controller's.
    :param suffix: the file's suffix (``.mcap``, ``.csv``).
    :param prefix: put before the scenario (``graph-`` for a series without a bag).
    :return: the path, relative to the working directory.
    """
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    n = 1
    while True:
        tail = '' if n == 1 else f'-{n}'
        path = Path('runs') / f'{prefix}{scenario}-{controller}-{stamp}{tail}{suffix}'
        if not any(path.with_suffix(s).exists() for s in ('.mcap', '.csv', suffix)):
            return path
        n += 1


def default_series(scenario: str, controller: str, record: Path | None) -> Path:
    """Return the time series of a `uam run` without --out.

    Beside the bag with its name (FILE.csv for FILE.mcap), else (no bag, or that name taken)
    a new runs/graph-<scenario>-<controller>-<UTC time>.csv: a run never replaces an earlier
    run's series unless --out names it.

    :param scenario: the scenario's name; ``controller`` the controller's.
    :param record: the run's bag (None: not recorded).
    :return: the path.
    """
    sibling = record.with_suffix('.csv') if record is not None else None
    if sibling is not None and sibling != record and not sibling.exists():
        return sibling
    return default_bag(scenario, controller, '.csv', 'graph-')


def _common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--config', default=None, metavar='DIR',
                        help='config folder (default: the checkout\'s config/)')
    parser.add_argument('--duration', type=DURATION, default=None,
                        help='simulated seconds (default: scenario.duration)')
    parser.add_argument('--plant', choices=('multibody', 'paper'), default=None,
                        help='override the plant')
    parser.add_argument('--params-file', action='append', default=[], metavar='YAML',
                        help='extra parameter file applied last, for every node (repeatable)')
    parser.add_argument('--realtime', action='store_true',
                        help='real-time mode: the plant paced on the wall clock, latest '
                             'commands held (default: lockstep, deterministic)')
    parser.add_argument('--rtf', type=RTF, default=None, metavar='X',
                        help='real-time mode: target real-time factor (default 1.0)')
    parser.add_argument('--command-timeout', type=COMMAND_TIMEOUT, default=None, metavar='S',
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
    extra = [*trajectory_files(args), *(getattr(args, 'params_file', None) or [])]
    return dict(duration=args.duration, lockstep=not getattr(args, 'realtime', False),
                extra_params=extra or None,
                progress=not getattr(args, 'no_progress', False), node_params={SIM: sim},
                plant=getattr(args, 'plant', None), isolated=getattr(args, 'isolated', False))


def trajectory_files(args) -> list[Path]:
    """Return the file of ``--trajectory`` (none without it), read after the config's own.

    :param args: the parsed command line (``trajectory``, ``config``, ``scenario``,
        ``controller``).
    :return: a list of none or one file.
    :raises uam_core.params.ParamError: one line, for a trajectory with no file in
        config/trajectories.
    """
    name = getattr(args, 'trajectory', None)
    if name is None:
        return []
    return [params_mod.config_files(_config_dir(args), args.scenario, args.controller,
                                    name)[2]]


def _config_dir(args) -> Path:
    if getattr(args, 'config', None):
        return Path(args.config)
    for d in (Path.cwd(), *Path.cwd().parents):
        if (d / 'config' / 'uam.yaml').is_file():
            return d / 'config'
    return DEFAULT_CONFIG


def _fail(exc: GraphError) -> int:
    debug.reraise(exc)
    where = f' (logs: {exc.log_dir})' if exc.log_dir else ''
    print(f'uam run: {exc}{where}', file=sys.stderr)
    return exc.code


def main_run(args: argparse.Namespace) -> int:
    """Run `uam run`: the node graph once, checked before anything starts.

    :param args: the parsed command line.
    :return: the exit status: 0 on success, 1 if a node failed or the run was degraded, 2 on
        bad input (one line, nothing started), 130 on Ctrl-C.
    """
    if getattr(args, 'record', None) and getattr(args, 'no_record', False):
        print('uam run: --record and --no-record contradict each other', file=sys.stderr)
        return 2
    if getattr(args, 'rtf', None) is not None and not getattr(args, 'realtime', False):
        print('uam run: --rtf applies to --realtime runs only', file=sys.stderr)
        return 2
    view = (args.view_host, int(args.view_port)) if getattr(args, 'view', False) else None
    if view and getattr(args, 'no_record', False):
        print('uam run: --view shows what the recorder takes: drop --no-record',
              file=sys.stderr)
        return 2
    record = None
    if not getattr(args, 'no_record', False):
        record = Path(args.record) if getattr(args, 'record', None) else default_bag(
            args.scenario, args.controller)
    out = getattr(args, 'out', None) or default_series(args.scenario, args.controller, record)
    try:  # (a ParamError is a ValueError)
        check_ros_domain_id()
        # the files are checked here as batch mode checks them (the nodes would refuse a
        # bad value too, but only once every process has started: exit 1 after seconds)
        files = params_mod.config_files(_config_dir(args), args.scenario, args.controller,
                                        getattr(args, 'trajectory', None))
        check_run_files([*files, *(Path(f) for f in args.params_file or ())])
        for option, path in (('--out', out), ('--trace', getattr(args, 'trace', None))):
            check_output_kind(option, path)
        if record is not None:
            check_new_file('--record', record)
        if view is not None:
            check_port_free(*view)
    except params_mod.ParamError as exc:  # the very line `uam batch` prints for the files
        debug.reraise(exc)
        print(f'uam: error: {exc}', file=sys.stderr)
        return 2
    except ValueError as exc:
        debug.reraise(exc)
        print(f'uam run: {exc}', file=sys.stderr)
        return 2
    try:
        with Signals():
            result = run_graph(_config_dir(args), args.scenario, args.controller,
                               json_out=bool(getattr(args, 'json', False)),
                               trace_file=getattr(args, 'trace', None),
                               log_dir=getattr(args, 'log_dir', None), csv_out=out,
                               record=record, view=view, **_run_kwargs(args))
    except (GraphInterrupted, KeyboardInterrupt):
        print(f'uam run: interrupted; all nodes stopped; {_what_was_kept(record)}',
              file=sys.stderr)
        return 130
    except GraphError as exc:
        return _fail(exc)
    degraded = degraded_line(result)
    if degraded:  # lost messages, a flight on the failsafe, real time not held
        print(f'uam run: {degraded}', file=sys.stderr)
        return 1
    return 0


def _what_was_kept(record: Path | None) -> str:
    """Say where an interrupted run's flight is: its bag (closed, marked incomplete) or none."""
    if record is None:
        return 'nothing was recorded (--no-record)'
    if record.exists() and record.stat().st_size > 0:
        return f'the flight so far is in {record} (its metrics: uam analyze {record})'
    return f'no bag: stopped before the recorder started ({record} not written)'


def check_paper_models(args: argparse.Namespace) -> None:
    """Check the files of every run of `uam paper` before it writes anything.

    The config's files of each scenario and controller, then --params-file, as
    :func:`check_run_files` checks those of `uam run`.

    :param args: the parsed command line (``config``, ``params_file``).
    :raises uam_core.params.ParamError: one line naming the file and the key.
    """
    from .paper import CONTROLLERS, SCENARIOS
    extra = [Path(f) for f in getattr(args, 'params_file', None) or ()]
    for scen in SCENARIOS:
        for ctrl in CONTROLLERS:
            files = params_mod.config_files(_config_dir(args), scen, ctrl)
            check_run_files([*files, *extra])


def paper_jobs(requested: int | None) -> int:
    """Return how many graph runs `uam paper` runs at once.

    --jobs, else 2 where this process may use 2 cores or more (uam_tools.paper_runs says
    why) and 1 otherwise. Runs side by side need a domain id each, so a ROS_DOMAIN_ID of the
    user's (used as it is) means one.

    :param requested: --jobs (None: not given).
    :return: the number of runs at a time.
    :raises ValueError: --jobs above 1 with ROS_DOMAIN_ID set.
    """
    own_domain = bool(os.environ.get('ROS_DOMAIN_ID', '').strip())
    if requested is not None:
        if requested > 1 and own_domain:
            raise ValueError(f'--jobs {requested}: runs side by side need a domain id each; '
                             'unset ROS_DOMAIN_ID (each run then takes a free one) or use '
                             '--jobs 1')
        return requested
    return 2 if len(os.sched_getaffinity(0)) >= 2 and not own_domain else 1


def main_paper(args: argparse.Namespace, staging: Path | None = None) -> int:
    """Run `uam paper` on the node graph: each scenario with each controller, recorded.

    Each run is a recorded `uam run` (uam_tools.paper_runs). The table, metrics.json and
    figures are made from the MCAP files by the offline analysis (as `uam analyze` /
    `uam plot` would), beside each run's CSV. Everything is written into ``staging`` and
    moved into ``--out`` once every run is done: an interrupted or failed run leaves the
    paper there as it was and says where the partial runs are.

    :param args: the parsed command line.
    :param staging: the folder to write into (uam_tools.paper.staging_dir; default: a new
        one beside ``--out``).
    :return: the exit status: 0, 1 (a run failed or was degraded), 2 (bad input), 130.
    """
    from .analysis import AnalysisError
    from .bag import BagError
    from .paper import (CONTROLLERS, SCENARIOS, animation_names, publish, staging_dir,
                        write_paper_outputs)
    from .paper_runs import run_paper_graph

    out = Path(getattr(args, 'out', None) or 'out/paper')
    try:
        check_ros_domain_id()
        jobs = paper_jobs(getattr(args, 'jobs', None))
    except ValueError as exc:
        debug.reraise(exc)
        print(f'uam paper: {exc}', file=sys.stderr)
        return 2
    staging = staging_dir(out) if staging is None else staging
    kept = f'{out} is as it was; the runs done so far are in {staging}'
    start = time.monotonic()
    kwargs = _run_kwargs(args)
    skip_animations = getattr(args, 'no_animations', False)
    try:
        with Signals():
            runs, metrics, degraded = run_paper_graph(
                _config_dir(args), [(s, c) for s in SCENARIOS for c in CONTROLLERS], staging,
                kwargs, jobs)
    except (GraphInterrupted, KeyboardInterrupt):
        print(f'uam paper: interrupted; all nodes stopped; {kept}', file=sys.stderr)
        return 130
    except GraphError as exc:
        code = _fail(exc)
        print(f'uam paper: {kept}', file=sys.stderr)
        return code
    except (AnalysisError, BagError) as exc:
        debug.reraise(exc)
        print(f'uam paper: {exc}; {kept}', file=sys.stderr)
        return 1
    for m in metrics:  # where the bags will be, not where they were recorded
        if 'bag' in m:
            m['bag'] = str(out / Path(m['bag']).name)
    write_paper_outputs(runs, metrics, staging, f'table, {len(runs)} bags and time series in '
                        f'{out}/ '
                        f'(node graph, {time.monotonic() - start:.1f} s)', kwargs['progress'],
                        final=out, animations=not skip_animations)
    publish(staging, out, animation_names() if skip_animations else ())
    for line in degraded:
        print(f'uam paper: {line}', file=sys.stderr)
    return 1 if degraded else 0


def main(argv: Iterable[str] | None = None) -> int:
    """Run `uam run` stand-alone (python -m uam_tools.run_commands ...).

    :param argv: the arguments (default: sys.argv[1:]).
    :return: the exit status of :func:`main_run`.
    """
    parser = add_run_arguments(argparse.ArgumentParser(
        prog='uam run', description='Run the ROS 2 node graph (four processes) once.'))
    return main_run(parser.parse_args(None if argv is None else list(argv)))


if __name__ == '__main__':
    raise SystemExit(main())
