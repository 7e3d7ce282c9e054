"""The paper's experiment: its scenarios and controllers, its RMSE table, our outputs."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')

#: What a `uam paper` folder holds: written before the first run replaces anything in it.
STAMP = 'paper.json'


CONTROLLERS = ('stwca', 'pid', 'implicit_stw')  # the paper's two, then ours (issue 11)


# Section IV of the paper: end-effector position [m] and rotation RMSE.
PAPER_RMSE = {
    ('nominal', 'stwca'): (0.1187, 6.8767e-4), ('nominal', 'pid'): (0.1261, 0.0246),
    ('uav_force_x', 'stwca'): (0.1226, 0.0011), ('uav_force_x', 'pid'): (0.1279, 0.0256),
    ('tip_mass', 'stwca'): (0.1187, 7.1349e-4), ('tip_mass', 'pid'): (0.1519, 3.5637),
}


def paper_table(metrics: list[dict]) -> str:
    """Return our RMSE beside the paper's (section IV), one row per run.

    :param metrics: the runs' metrics (scenario, controller, pos_rmse [m], rot_rmse [rad]).
    :return: the table's lines (nan where the paper has no figure) and, per scenario, whether
        STWCA beat PID.
    """
    rows = ['scenario      controller     pos RMSE [m]          rot RMSE [rad]',
            '                             ours      paper       ours        paper']
    for m in metrics:
        pp = PAPER_RMSE.get((m['scenario'], m['controller']), (float('nan'),) * 2)
        rows.append(f"{m['scenario']:<13} {m['controller']:<12} {m['pos_rmse']:<9.4f} "
                    f"{pp[0]:<11.4f} {m['rot_rmse']:<11.4g} {pp[1]:.4g}")
    wins = []
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        by = {m['controller']: m for m in metrics if m['scenario'] == scen}
        if 'stwca' in by and 'pid' in by:
            for key in ('pos_rmse', 'rot_rmse'):
                ok = by['stwca'][key] < by['pid'][key]
                wins.append(f"{scen} {key[:3]}: STWCA {'<' if ok else '>='} PID")
    return '\n'.join(rows + ([''] + wins if wins else []))


# The animations `uam paper` writes beside its figures, one per run: 4 frames per second at
# 3x real time (a 30 s run: 41 frames, about 3 s to render here), against `uam animate`'s
# 20 fps in real time (600 frames, 40 s), so that six of them cost well under the runs.
ANIMATION_FPS = 4.0
ANIMATION_SPEED = 3.0


def write_animations(runs, out: Path, progress: bool = True) -> list[Path]:
    """Write an animation of each run: `out`/<scenario>-<controller>.gif.

    uam_tools.animate at ANIMATION_FPS and ANIMATION_SPEED.

    :param runs: the runs (uam_tools.runs.RunData).
    :param out: the folder.
    :param progress: a progress bar on a terminal.
    :return: the files written.
    :raises AnimationError: a run cannot be animated.
    """
    from .animate import flight_of_run, progress_bar, render
    files = []
    for run in runs:
        name = f'{run.scenario}-{run.controller}.gif'
        bar = progress_bar(f'uam paper: animating {name}') if progress else None
        files.append(render(flight_of_run(run), out / name, ANIMATION_FPS, ANIMATION_SPEED,
                            bar).path)
    return files


# What the workers of render_outputs draw: set in the parent before they fork, so that the
# runs (tens of MB of arrays) are not pickled to them.
_RENDER: dict = {}


def _render_task(task):
    runs, out = _RENDER['runs'], _RENDER['out']
    if task == 'figures':
        from .plots import paper_figures
        return paper_figures(runs, out)
    return write_animations([runs[task]], out, progress=False)


def render_outputs(runs, out: Path, progress: bool = True,
                   animations: bool = True) -> tuple[list[Path], list[Path]]:
    """Draw the figures and one animation per run, on the process's cores at once.

    The figures and each animation are one task each, on a pool of forked workers (one per
    core, at most 4): drawn one after another they took 29 s of the paper's 2-2.5 min here
    (figures 12.5 s, nine animations 16.5 s), on one core while the other was idle. The
    files are the same as drawn in one process. With one core, or ``UAM_RENDER_JOBS=1``,
    they are drawn in this process.

    :param runs: the runs (uam_tools.runs.RunData), in table order; each gets its
        ``extra['error_split']`` here (the page reads it).
    :param out: the folder.
    :param progress: a progress bar on a terminal (tasks done of all).
    :param animations: draw the animations (False: the figures only, `--no-animations`).
    :return: (the figures, the animations) written.
    :raises AnimationError: a run cannot be animated.
    """
    from .analysis import error_split_of
    from .animate import progress_bar
    for r in runs:  # (in the parent: the page needs it, and the figures' worker too)
        if 'error_split' not in r.extra:
            r.extra['error_split'] = error_split_of(r)
    tasks = ['figures', *(range(len(runs)) if animations else ())]
    bar = progress_bar('uam paper: figures and animations') if progress else None
    jobs = int(os.environ.get('UAM_RENDER_JOBS', '0') or 0) or min(4, len(os.sched_getaffinity(0)))
    results: dict = {}
    _RENDER.update(runs=runs, out=out)
    try:
        if jobs <= 1:
            for i, task in enumerate(tasks):
                results[task] = _render_task(task)
                if bar:
                    bar(i + 1, len(tasks))
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed
            with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context('fork')) \
                    as pool:
                futures = {pool.submit(_render_task, task): task for task in tasks}
                for i, done in enumerate(as_completed(futures)):
                    results[futures[done]] = done.result()
                    if bar:
                        bar(i + 1, len(tasks))
    finally:
        _RENDER.clear()
    return results['figures'], [f for i in tasks[1:] for f in results[i]]


def write_paper_outputs(runs, metrics, out: Path, what: str, progress: bool = True,
                        final: Path | None = None, animations: bool = True) -> None:
    """Write the outputs of a `uam paper` run and print its table and a summary.

    The RMSE table, metrics.json, the figures, one animation per run and the page
    (index.html, with interactive figures).

    :param runs: the runs (uam_tools.runs.RunData), in table order.
    :param metrics: their metrics, in the same order.
    :param out: the folder written (the staging folder, :func:`staging_dir`).
    :param what: the summary's description of the runs.
    :param progress: a progress bar for the animations on a terminal.
    :param final: the folder the outputs are moved to afterwards (:func:`publish`), named
        in the summary (default ``out``).
    :param animations: draw one animation per run (False: none, `uam paper
        --no-animations`; :func:`publish` then removes the runs' animations of an earlier
        paper from ``final``, which would not show these runs).
    :raises OSError: if the folder cannot be written.
    """
    table = paper_table(metrics)
    (out / 'rmse_table.txt').write_text(table + '\n')
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    figs, drawn = render_outputs(runs, out, progress, animations)
    from .report_page import write_report
    page = write_report(out, metrics, PAPER_RMSE, figs, runs=runs)
    print(table)
    page = (final or out) / page.name
    print(f'\n{len(figs)} figures, {len(drawn)} animations, {what}; the page: {page}')


def staging_dir(out: Path) -> Path:
    """Make a new folder beside ``out`` for a `uam paper` run to write into.

    Every output goes there first and moves into ``out`` only once every run is done
    (:func:`publish`): an interrupted or failed run leaves ``out`` as it was, its bags
    and page consistent, and the partial runs in this folder.

    :param out: the paper's folder (it need not exist).
    :return: the new folder, ``<out>.partial-<random>`` in ``out``'s parent.
    :raises OSError: if it cannot be made.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f'{out.name}.partial-', dir=out.parent))


def animation_names() -> list[str]:
    """Return the file names of the paper runs' animations (``<scenario>-<controller>.gif``)."""
    return [f'{s}-{c}.gif' for s in SCENARIOS for c in CONTROLLERS]


def publish(staging: Path, out: Path, remove: Iterable[str] = ()) -> None:
    """Move every output of ``staging`` into ``out``, replacing those of the same name.

    Each file by one rename (the same file system: ``staging`` is beside ``out``), the
    stamp last, then ``staging`` is removed. Files of ``out`` that this run did not write
    stay, but for those named in ``remove`` (removed before the stamp moves).

    :param staging: the folder of :func:`staging_dir`.
    :param out: the paper's folder.
    :param remove: names of files of ``out`` that no longer belong to it (an earlier
        paper's animations when this one drew none).
    :raises OSError: if a file cannot be moved or removed.
    """
    out.mkdir(parents=True, exist_ok=True)
    for name in remove:
        (out / name).unlink(missing_ok=True)
    for f in sorted(staging.iterdir(), key=lambda f: f.name == STAMP):
        target = out / f.name
        if f.is_dir() and target.is_dir():
            shutil.rmtree(target)
        os.replace(f, target)
    staging.rmdir()


def default_out(duration: float | None) -> Path:
    """Return the default folder of `uam paper`.

    out/paper for the paper's runs; out/paper-<duration>s for runs shortened by --duration,
    so that a short trial never replaces the full-length bags and table.

    :param duration: --duration [s], None for each scenario's own.
    :return: the folder, relative to the working directory.
    """
    return Path('out/paper') if duration is None else Path(f'out/paper-{duration:g}s')


def claim_out_dir(out: Path, duration: float | None, mode: str, force: bool = False,
                  stamp_dir: Path | None = None) -> None:
    """Check that `uam paper` may write into ``out``, and write this run's stamp.

    Refuses to replace a paper made with another --duration (its STAMP says which; a
    folder with outputs but no stamp holds full-length runs, as every `uam paper` before
    the stamp wrote them to out/paper).

    :param out: the paper's folder.
    :param duration: the runs' duration [s], None for each scenario's own.
    :param mode: 'batch' or 'graph'.
    :param force: replace anyway.
    :param stamp_dir: where the stamp is written (the staging folder, moved into ``out``
        with the outputs; default ``out``).
    :raises ValueError: one line naming the folder, when refused.
    :raises OSError: when the folder cannot be written.
    """
    if out.exists() and not out.is_dir():
        raise ValueError(f'--out {out}: not a folder (the paper writes a folder of tables, '
                         f'figures and bags)')
    stamp = out / STAMP
    before = None
    try:
        before = json.loads(stamp.read_text())
    except FileNotFoundError:
        bags = [f'{s}-{c}.mcap' for s in SCENARIOS for c in CONTROLLERS]
        made = [f for f in ('rmse_table.txt', 'metrics.json', *bags) if (out / f).exists()]
        if made:
            before = {'duration': None}
    except (OSError, ValueError):
        before = {'duration': 'unknown'}
    if before is not None and not isinstance(before, dict):
        before = {'duration': 'unknown'}
    if before is not None and before.get('duration', None) != duration and not force:
        def said(d):
            return 'full-length runs' if d is None else f'{d} s runs'
        raise ValueError(f'{out} holds a paper of {said(before.get("duration"))} ({STAMP}); '
                         f'refusing to replace it with {said(duration)}: pass --force, or '
                         f'another --out')
    # a batch paper would leave a graph paper's bags beside a page that no longer shows them
    # (a graph paper over a batch one replaces all it had)
    if before is not None and before.get('mode') == 'graph' and mode == 'batch' and not force:
        raise ValueError(f'{out} holds a paper of graph runs and their bags ({STAMP}); '
                         f'refusing to replace it with batch runs: pass --force, or '
                         f'another --out')
    if stamp_dir is None:  # else `out` is made only when the finished runs move in
        out.mkdir(parents=True, exist_ok=True)
    (stamp_dir or out).joinpath(STAMP).write_text(
        json.dumps({'duration': duration, 'mode': mode}) + '\n')
