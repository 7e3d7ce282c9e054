"""`uam paper` on the node graph: its recorded runs, `jobs` at a time.

Why more than one at a time: a composed lockstep run keeps one core busy with its
container and part of another with its recorder and DDS, so on this 2-core machine one run
leaves about a third of the machine idle; two runs side by side finish the paper's runs
about 1.4x sooner. Lockstep runs are deterministic, so the table does not change; each run's
real-time factor is lower, as the two share the cores (the summary says so).

Runs are threads of this process, each driving its own processes (graph.run_graph, with
its own domain id). A signal reaches only the main thread: it sets a stop event that every
run's monitor checks, and each run then stops its processes as on Ctrl-C, its bag closed.
"""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path

from .graph import run_graph
from .results import degraded_line

#: The keys of a run's result that the paper's metrics take from the run rather than the bag.
RUN_KEYS = ('plant', 'wall_time', 'steps_per_second', 'real_time_factor', 'bag', 'recorded',
            'published')


def _one_run(config_dir: Path, scenario: str, controller: str, out: Path, kwargs: dict,
             stop: threading.Event, say) -> tuple:
    """Run one recorded run and return what the paper keeps of it.

    One recorded run and what the paper keeps of it: (RunData read from its bag,
    metrics, the degraded line or '').
    """
    from .analysis import read_run
    from .runs import write_csv
    if stop.is_set():
        raise KeyboardInterrupt
    say(f'{scenario}/{controller} on the node graph')
    start = time.monotonic()
    keep: dict = {}
    bag_path = out / f'{scenario}-{controller}.mcap'
    result = run_graph(config_dir, scenario, controller, json_out=None, keep_run=keep,
                       record=bag_path, stop=stop, **kwargs)
    write_csv(keep['run'], out / f'{scenario}-{controller}.csv')
    run = read_run(bag_path)
    metrics = run.metrics()  # from the file; timing and recording counts from the run
    metrics.update({k: result[k] for k in RUN_KEYS if k in result})
    say(f'{scenario}/{controller} done in {time.monotonic() - start:.1f} s')
    return run, metrics, degraded_line(result)


def run_paper_graph(config_dir: Path, pairs, out: Path, kwargs: dict, jobs: int = 1):
    """Run each (scenario, controller) of `pairs` on the node graph, recorded into `out`.

    :param config_dir: the config folder.
    :param pairs: (scenario, controller) in table order.
    :param out: the folder of the bags and CSVs (<scenario>-<controller>.mcap / .csv).
    :param kwargs: run_graph's keyword arguments common to every run (its progress bar is
        shown only when one run goes at a time).
    :param jobs: how many runs go at once (>= 1).
    :return: (runs, metrics, degraded lines), in the order of `pairs`.
    :raises GraphError: a run failed (the others are stopped first).
    :raises KeyboardInterrupt: a signal came; every run was stopped, its bag closed.
    """
    pairs = list(pairs)
    progress = bool(kwargs.get('progress', True))
    run_kwargs = dict(kwargs, progress=progress and jobs == 1)

    def say(line: str) -> None:
        if progress:
            print(f'uam paper: {line}', file=sys.stderr, flush=True)

    stop = threading.Event()
    futures: list[Future] = []
    with ThreadPoolExecutor(max_workers=max(1, int(jobs)),
                            thread_name_prefix='uam-paper') as pool:
        try:
            futures = [pool.submit(_one_run, config_dir, scen, ctrl, out, run_kwargs, stop,
                                   say) for scen, ctrl in pairs]
            pending = set(futures)
            while pending:  # in short waits, so that a signal reaches this thread
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for future in done:
                    if future.exception() is not None:
                        raise future.exception()
        except BaseException:
            stop.set()  # the running runs stop as on Ctrl-C; the queued ones never start
            for future in futures:
                future.cancel()
            wait(futures)
            raise
    results = [future.result() for future in futures]
    return ([r[0] for r in results], [r[1] for r in results],
            [f'{scen}/{ctrl}: {r[2]}' for (scen, ctrl), r in zip(pairs, results) if r[2]])
