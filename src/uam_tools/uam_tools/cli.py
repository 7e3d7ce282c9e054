"""The `uam` command line: batch runs, the paper reproduction, the node graph, bags.

Every error the user can cause ends in one line on stderr (`uam: error: ...`) and exit
status 2; nothing already written is removed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from uam_core import params as params_mod

from .paper import (CONTROLLERS, SCENARIOS, animation_names, claim_out_dir, default_out,
                    publish, staging_dir, write_paper_outputs)
from .batch_run import Interrupted, run_batch
from .results import format_metrics


class UserError(Exception):
    """Bad input from the user: printed as one line."""


def repo_config_dir() -> Path:
    """config/ of this checkout: from the working directory up, else beside the sources."""
    for d in (Path.cwd(), *Path.cwd().parents):
        if (d / 'config' / 'uam.yaml').is_file():
            return d / 'config'
    here = Path(__file__).resolve()
    for d in here.parents:
        if (d / 'config' / 'uam.yaml').is_file():
            return d / 'config'
    raise UserError('cannot find config/uam.yaml (run from the repository or pass --config)')


def load_params(args) -> tuple[dict, list[Path]]:
    """Load the parameters of a batch run: the config files, then --params-file.

    :param args: the parsed command line (``config``, ``scenario``, ``controller``,
        ``trajectory``, ``params_file``, ``plant``).
    :return: (the checked parameters, the files read in override order).
    :raises uam_core.params.ParamError: one line naming the file and the key.
    :raises UserError: when no config folder is found.
    """
    config = Path(args.config) if args.config else repo_config_dir()
    files = params_mod.config_files(config, args.scenario, args.controller,
                                    getattr(args, 'trajectory', None))
    files += [Path(f) for f in getattr(args, 'params_file', None) or []]
    p = params_mod.load(files)
    if getattr(args, 'plant', None):
        p['scenario.plant'] = args.plant
    return p, files


def default_batch_csv(scenario: str, controller: str, trajectory: str) -> Path:
    """Return the time series `uam batch` writes without --out.

    runs/batch-<scenario>-<controller>.csv for the helix (the name it always had, which
    the README's examples use), runs/batch-<scenario>-<controller>-<trajectory>.csv for
    another trajectory, so that a lemniscate run does not replace the helix's.

    :param scenario: --scenario; ``controller``: --controller.
    :param trajectory: the run's ``trajectory`` (from --trajectory or a parameter file).
    :return: the path, relative to the working directory.
    """
    tail = '' if trajectory == 'helix' else f'-{trajectory}'
    return Path('runs') / f'batch-{scenario}-{controller}{tail}.csv'


def cmd_batch(args) -> int:
    """Run `uam batch`: one run in-process, its time series and metrics.

    :param args: the parsed command line.
    :return: the exit status (0, or 130 when interrupted).
    :raises UserError: for bad input (one line, exit 2 in :func:`main`).
    """
    from .runs import check_output_paths, from_simulation, write_csv
    p, _ = load_params(args)
    out = Path(args.out) if args.out else default_batch_csv(args.scenario, args.controller,
                                                            p['trajectory'])
    try:
        from .run_commands import check_output_kind
        for option, path in (('--out', out), ('--record', args.record)):
            check_output_kind(option, path)  # a FIFO would block the writer
        check_output_paths({'--out': out}, args.record)  # before the run, not after it
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.visual and not args.record:
        raise UserError('--visual adds topics to the --record bag: give --record')
    interrupted = None
    from .bag import BagError
    try:
        sim, result = run_batch(p, args.duration, f'{args.scenario}/{args.controller}',
                                not args.json, args.record, args.visual)
    except Interrupted as exc:  # report and keep what ran
        interrupted, sim, result = exc, exc.sim, exc.result
    except BagError as exc:  # the bag cannot be written
        raise UserError(str(exc)) from None
    run = from_simulation(sim)
    write_csv(run, out)
    result['time_series'] = str(out)
    if args.record:
        result['bag'] = str(args.record)
    if interrupted is not None:
        result['interrupted'] = True
    if args.json:
        print(json.dumps(result))
    else:
        print(format_metrics(result))
        print(f'  time series: {out}')
    if interrupted is not None:
        print(f'uam batch: {interrupted}; the time series and the bag hold what ran',
              file=sys.stderr)
        return 130
    return 0


def cmd_paper(args) -> int:
    """Run `uam paper`: the nine runs, their table, figures and page.

    :param args: the parsed command line.
    :return: the exit status.
    :raises UserError: for bad input (one line, exit 2 in :func:`main`).
    """
    from .runs import from_simulation, write_csv
    out = Path(args.out) if args.out else default_out(args.duration)
    args.out = str(out)
    try:
        from .run_commands import check_paper_models, check_ros_domain_id, paper_jobs
        if not args.batch:
            check_ros_domain_id()  # before the folder is claimed
            paper_jobs(args.jobs)
        check_paper_models(args)  # every model can fly, before anything is written
        # the runs write into a staging folder, moved into `out` once every run is done:
        # an interrupted run leaves the paper in `out` whole (its page, bags and table)
        staging = staging_dir(out)
        try:
            claim_out_dir(out, args.duration, 'batch' if args.batch else 'graph', args.force,
                          stamp_dir=staging)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)  # refused: nothing left behind
            raise
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not args.batch:
        from .run_commands import main_paper
        return main_paper(args, staging)
    runs, metrics = [], []
    start = time.perf_counter()
    try:
        for scen in SCENARIOS:
            for ctrl in CONTROLLERS:
                args.scenario, args.controller = scen, ctrl
                p, _ = load_params(args)
                try:
                    sim, result = run_batch(p, args.duration, f'{scen}/{ctrl}',
                                            not args.no_progress)
                except Interrupted:
                    raise KeyboardInterrupt from None  # the table needs every run
                run = from_simulation(sim)
                write_csv(run, staging / f'{scen}-{ctrl}.csv')
                runs.append(run)
                metrics.append(result)
        write_paper_outputs(runs, metrics, staging, f'table and time series in {out}/ '
                            f'({time.perf_counter() - start:.1f} s)', not args.no_progress,
                            final=out, animations=not args.no_animations)
    except KeyboardInterrupt:
        print(f'uam paper: interrupted; {out} is as it was; the runs done so far are in '
              f'{staging}', file=sys.stderr)
        return 130
    except BaseException:
        print(f'uam paper: {out} is as it was; the runs done so far are in {staging}',
              file=sys.stderr)
        raise
    publish(staging, out, animation_names() if args.no_animations else ())
    return 0


def _warn(msg: str) -> None:
    print(f'uam: warning: {msg}', file=sys.stderr)


def _bag_errors():
    from .analysis import AnalysisError
    from .bag import BagError
    return (AnalysisError, BagError)


def cmd_analyze(args) -> int:
    """Run `uam analyze`: the metrics of a recorded run.

    :param args: the parsed command line.
    :return: 0.
    :raises UserError: for a file that is not a run.
    """
    from .analysis import format_analysis, metrics_of
    try:
        m = metrics_of(args.file, _warn)
    except _bag_errors() as exc:
        raise UserError(str(exc)) from None
    print(json.dumps(m) if args.json else format_analysis(m))
    return 0


def cmd_plot(args) -> int:
    """Run `uam plot`: the paper's figures of recorded runs.

    :param args: the parsed command line.
    :return: 0.
    :raises UserError: for a file that is not a run.
    """
    from .analysis import read_run
    from .plots import paper_figures
    runs = []
    for f in args.files:
        try:
            runs.append(read_run(f, _warn))
        except _bag_errors() as exc:
            raise UserError(str(exc)) from None
    files = paper_figures(runs, args.out)
    print('\n'.join(str(f) for f in files))
    return 0


def cmd_compare(args) -> int:
    """Run `uam compare`: the metrics of recorded runs side by side.

    :param args: the parsed command line.
    :return: 0.
    :raises UserError: for a file that is not a run.
    """
    from .analysis import compare_table, metrics_of, run_label
    metrics = []
    files = [args.a, args.b, *args.more]
    try:
        for f in files:
            said: list[str] = []

            def warn(message, _said=said):
                _said.append(message)
                _warn(message)
            m = metrics_of(f, warn)
            if said:  # a damaged bag or an incomplete run: marked in the table and the JSON
                m['warnings'] = said
            metrics.append(m)
    except _bag_errors() as exc:
        raise UserError(str(exc)) from None
    labels = [run_label(m) for m in metrics]
    for f, m, label in zip(files, metrics, labels):
        if labels.count(label) > 1:  # runs of one config (tuned gains, reruns): by file
            label = f'{label} ({Path(f).name})'
        m['label'] = label + (' (!)' if 'warnings' in m else '')
    print(json.dumps(metrics) if args.json else compare_table(metrics))
    if any('warnings' in m for m in metrics) and not args.json:
        print('(!) damaged bag or incomplete run: see the warnings above')
    return 0


def cmd_bag_check(args) -> int:
    """Run `uam bag check`: what a bag holds, record by record.

    :param args: the parsed command line.
    :return: 0 for an intact bag, 1 for a damaged one (also one cut inside its header).
    :raises UserError: for a file that is not a bag (exit 2).
    """
    from .bag import BagError, CheckReport, DamagedBag, check
    try:
        r = check(args.file)
    except DamagedBag as exc:  # a bag, damaged before its first record: exit 1, as damaged
        r = CheckReport.nothing_recovered(exc)
    except BagError as exc:  # not a bag at all (missing, a folder, not MCAP): bad input
        raise UserError(str(exc)) from None
    if args.json:
        print(json.dumps(r.to_dict()))
    else:
        state = 'intact' if r.readable else f'damaged: {r.error}'
        print(f'{r.path}: {state}')
        print(f'  {r.message_count} messages recovered in {len(r.messages)} topics'
              + (f', up to t={r.last_log_time_ns * 1e-9:.3f} s' if r.last_log_time_ns else ''))
        for topic, n in sorted(r.messages.items()):
            print(f'  {topic:<24} {n:>8}  {r.topics.get(topic, "")}')
        said = run_status_line(r.metadata)
        if said:
            print(f'  {said}')
    return 0 if r.readable else 1


def run_status_line(metadata: dict) -> str:
    """Return what a recorded run's bag says of the run itself.

    The ``uam_run_status`` the recorder writes.

    :param metadata: the bag's metadata records.
    :return: the line; '' for a bag without it (bags older than the status).
    """
    status = metadata.get('uam_run_status')
    if not status:
        if metadata.get('uam_run', {}).get('source') == 'graph':  # the recorder never closed it
            return ('run: UNKNOWN: the bag has no run status (the recorder did not finish it: '
                    'killed, or the file cut short)')
        return ''
    if status.get('complete') == 'true':
        return 'run: complete (everything published was recorded, nothing went wrong)'
    try:
        problems = json.loads(status.get('problems', '[]'))
    except ValueError:
        problems = [status.get('problems', '')]
    return 'run: INCOMPLETE: ' + '; '.join(map(str, problems))


def cmd_replay(args) -> int:
    """Run `uam replay`: republish a recorded run.

    :param args: the parsed command line.
    :return: 0.
    :raises UserError: for a bad bag or view.
    """
    from .bag import BagError
    from .replay import replay
    from .view import ViewError
    from .processes import Signals
    _ros_env()
    try:
        with Signals():  # SIGINT and SIGTERM: KeyboardInterrupt, even mid-sleep
            counts = replay(args.file, args.rate, args.topics, args.wait,
                            log=lambda m: print(m, file=sys.stderr, flush=True),
                            view=(args.view_host, args.view_port) if args.view else None)
    except (BagError, ViewError) as exc:
        raise UserError(str(exc)) from None
    print(f'replayed {sum(counts.values())} messages on {len(counts)} topics from {args.file}')
    return 0


_LEASES = []  # domain ids this process holds until it exits


def _ros_env() -> None:
    """Set loopback-only discovery and a domain id for what this process starts.

    Loopback-only discovery for anything this process starts (docs/design.md section
    4), and a domain id: the caller's ROS_DOMAIN_ID, else a fresh one no other run holds
    (said).
    """
    import os
    from .run_commands import check_ros_domain_id
    try:
        check_ros_domain_id()
    except ValueError as exc:
        raise UserError(str(exc)) from None
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not os.environ.get('ROS_DOMAIN_ID', '').strip():
        from .domains import allocate_domain_id
        _LEASES.append(allocate_domain_id())
        os.environ['ROS_DOMAIN_ID'] = str(_LEASES[-1].domain_id)
        print(f'uam: ROS_DOMAIN_ID not set: using {_LEASES[-1].domain_id}', file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    """Return the `uam` command line parser, every subcommand registered."""
    ap = argparse.ArgumentParser(prog='uam', description=__doc__.splitlines()[0])
    ap.add_argument('--debug', action='store_true',
                    help='on an error, the full traceback instead of one line, here and in '
                    'the node processes (as UAM_DEBUG=1; docs/contributing.md)')
    sub = ap.add_subparsers(dest='command', required=True)
    from .run_commands import DURATION
    from . import argtypes

    def common(sp, scenario=True):
        sp.add_argument('--config', help='config folder (default: ./config of the checkout)')
        sp.add_argument('--duration', type=DURATION, help='simulated seconds (default: scenario)')
        sp.add_argument('--plant', choices=('multibody', 'paper'), help='override the plant')
        sp.add_argument('--params-file', action='append', metavar='YAML',
                        help='extra parameter file applied last (repeatable)')
        if scenario:
            sp.add_argument('--scenario', default='nominal', help=f'one of {", ".join(SCENARIOS)}')
            sp.add_argument('--controller', default='stwca',
                            help=f'one of {", ".join(CONTROLLERS)}')
            sp.add_argument('--trajectory', default=None, metavar='NAME',
                            help='a file of config/trajectories (default: the helix of '
                            'config/mission.yaml)')

    b = sub.add_parser('batch', help='run one scenario in-process (deterministic, fast)')
    common(b)
    b.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    b.add_argument('--out', help='time-series CSV (default runs/batch-<scenario>-<controller>'
                   '.csv, with -<trajectory> before .csv for a trajectory other than the helix)')
    b.add_argument('--record', help='also write the run as an MCAP bag')
    b.add_argument('--visual', action='store_true', help='with --record: also /tf, /tf_static '
                   'and /robot_description, for 3D viewers (docs/visualization.md)')
    b.set_defaults(func=cmd_batch)

    pp = sub.add_parser('paper', help="3 scenarios x 3 controllers (the paper's two and "
                        "ours): RMSE table and figures")
    common(pp, scenario=False)
    pp.add_argument('--batch', action='store_true', help='in-process instead of the node graph')
    pp.add_argument('--out', default=None,
                    help='output folder (default out/paper; with --duration out/paper-<D>s)')
    pp.add_argument('--force', action='store_true',
                    help='replace a paper of another --duration in --out')
    pp.add_argument('--no-progress', action='store_true', help='no progress on stderr')
    pp.add_argument('--no-animations', action='store_true',
                    help='no animation per run (the slowest output: about half of the '
                    'drawing); the table, figures and page as always')
    pp.add_argument('--isolated', action='store_true',
                    help='on the node graph, one process per node (default: composed)')
    pp.add_argument('--jobs', type=argtypes.count, default=None, metavar='N',
                    help='on the node graph, runs at a time (default: 2 on a machine with 2 '
                    'cores or more unless ROS_DOMAIN_ID is set, else 1; lockstep runs give '
                    'the same table either way)')
    pp.set_defaults(func=cmd_paper)

    an = sub.add_parser('analyze', help='metrics of a recorded run (MCAP)')
    an.add_argument('file')
    an.add_argument('--json', action='store_true')
    an.set_defaults(func=cmd_analyze)

    pl = sub.add_parser('plot', help="the paper's figures from recorded runs")
    pl.add_argument('files', nargs='+')
    pl.add_argument('-o', '--out', default='out/plots', help='output folder')
    pl.set_defaults(func=cmd_plot)

    cp = sub.add_parser('compare', help='side-by-side metrics of recorded runs')
    cp.add_argument('a')
    cp.add_argument('b')
    cp.add_argument('more', nargs='*')
    cp.add_argument('--json', action='store_true')
    cp.set_defaults(func=cmd_compare)

    bg = sub.add_parser('bag', help='bag utilities')
    bsub = bg.add_subparsers(dest='bag_command', required=True)
    bc = bsub.add_parser('check', help='check a bag; report what can be recovered')
    bc.add_argument('file')
    bc.add_argument('--json', action='store_true')
    bc.set_defaults(func=cmd_bag_check)

    from .replay import add_arguments as replay_arguments
    rp = sub.add_parser('replay', help='republish a recorded run with its timing and /clock')
    replay_arguments(rp)
    rp.set_defaults(func=cmd_replay)
    from .view_commands import add_commands as add_view_commands
    add_view_commands(sub, repo_config_dir)  # uam urdf, uam animate

    from .run_commands import add_run_arguments, main_run
    r = sub.add_parser('run', help='run the ROS 2 node graph (composed, or --isolated)')
    add_run_arguments(r)
    r.set_defaults(func=main_run)
    from .sweep.command import add_sweep_parser
    add_sweep_parser(sub, repo_config_dir)
    return ap


def main(argv=None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run the `uam` command line.

    :param argv: the arguments (default: sys.argv[1:]).
    :param parser: the parser (default: :func:`build_parser`).
    :return: the exit status: 0, 1 (a run failed), 2 (bad input, one line), 130, 141.
    """
    from uam_core import debug
    args = (parser or build_parser()).parse_args(argv)
    if args.debug:
        debug.request()
    try:
        return args.func(args)
    except BrokenPipeError:  # `uam bag check f | head`: the reader left; not an error of ours
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the final flush must not fail again
        return 141  # as a process ended by SIGPIPE
    except (UserError, params_mod.ParamError) as exc:
        debug.reraise(exc)
        print(f'uam: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # an output path that cannot be written, a folder that is a file
        debug.reraise(exc)
        where = f'{exc.filename}: ' if getattr(exc, 'filename', None) else ''
        print(f'uam: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('uam: interrupted', file=sys.stderr)
        return 130
    except Exception as exc:  # one line, never a traceback, for model failures
        from uam_core.plant import PlantDiverged
        from uam_core.schedule import BadCommand
        if isinstance(exc, (PlantDiverged, BadCommand)):
            debug.reraise(exc)
            print(f'uam: error: simulation failed: {exc}', file=sys.stderr)
            return 1
        raise


if __name__ == '__main__':
    sys.exit(main())
