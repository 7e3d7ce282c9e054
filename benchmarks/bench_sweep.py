"""Sweep engine figures (issue 9): the local pool's throughput and a sweep's overhead.

The throughput of the local pool with 2 workers against 1, and the per-run overhead of a
sweep against a plain batch run of the same run.

* throughput: the same N runs (nominal helix, --duration each) through LocalPool(1) and
  LocalPool(2), wall time from the pool's start to the last result (the workers' start
  included, the forkserver's, paid once a command, not); target >= 1.8x on this 2-core
  machine.
* overhead: one run in a sweep (LocalPool(1), submitted, run, result back in the parent)
  against the same run in-process as `uam batch` does it (Simulation(p).run), alternated,
  the minimum (the least disturbed by other load) and the median of each printed, and the
  engine's own part (the round trip less the worker's time); target <= 5 %. The end-to-end
  `uam batch --json` command (interpreter start, imports, CSV) is printed beside.

    .venv/bin/python benchmarks/bench_sweep.py [--runs 8] [--duration 5] [--repeat 3]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / p) for p in ('uam_core', 'uam_tools')]

from uam_core import params  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools.sweep.engines import LocalPool  # noqa: E402

TARGET_SPEEDUP = 1.8
TARGET_OVERHEAD = 0.05


def jobs(p: dict, n: int, duration: float) -> list[dict]:
    """Return ``n`` sweep jobs of the parameters ``p``, ``duration`` [s] each."""
    return [{'sweep_id': 'bench', 'run_id': f'r{i:05d}', 'params': p, 'duration': duration,
             'bound': 1.0} for i in range(n)]


def pool_wall(workers: int, js: list[dict]) -> tuple[float, list[dict]]:
    """Wall time [s] of the runs `js` on a new pool of `workers`, and their outcomes."""
    t0 = time.perf_counter()
    pool = LocalPool(workers)
    outs = [out for _, out in pool.run(js)]
    wall = time.perf_counter() - t0
    bad = [o for o in outs if o['status'] != 'ok']
    if bad:
        raise SystemExit(f'bench_sweep: a run did not end ok: {bad[0]}')
    return wall, outs


def main() -> None:
    """Measure and print the figures (the module docstring's)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=8, help='runs of the throughput sweep')
    ap.add_argument('--duration', type=float, default=5.0, help='simulated seconds a run')
    ap.add_argument('--repeat', type=int, default=3, help='alternations of the overhead part')
    args = ap.parse_args()
    p = params.load(params.config_files(ROOT / 'config', 'nominal', 'stwca'))
    print(f'bench_sweep: {os.cpu_count()} cores; nominal/stwca runs of {args.duration:g} s')

    js = jobs(p, args.runs, args.duration)
    pool_wall(1, jobs(p, 1, 0.01))  # the forkserver (batch mode imported once) starts here
    w1, o1 = pool_wall(1, js)
    w2, o2 = pool_wall(2, js)
    speedup = w1 / w2
    # runs in progress at once, on average: the workers the pool kept busy, whatever the
    # other load of the machine did to the speed of each
    busy1, busy2 = (sum(o['run_wall_time'] for o in o) / w for o, w in ((o1, w1), (o2, w2)))
    print(f'  throughput, {args.runs} runs: 1 worker {args.runs / w1:.3f} runs/s '
          f'({w1:.1f} s), 2 workers {args.runs / w2:.3f} runs/s ({w2:.1f} s)')
    print(f'  speed-up 2 workers / 1: {speedup:.2f}x (target >= {TARGET_SPEEDUP}x: '
          f'{"met" if speedup >= TARGET_SPEEDUP else "NOT met"})')
    print(f'  runs in progress at once: {busy1:.2f} with 1 worker, {busy2:.2f} with 2; a run '
          f'took {statistics.median(o["run_wall_time"] for o in o1):.2f} s (median) alone, '
          f'{statistics.median(o["run_wall_time"] for o in o2):.2f} s beside another')

    # Overhead: the same run, in-process as `uam batch` runs it, then through a sweep worker,
    # alternated. One pool and one sweep (as in a sweep of many runs): with one worker the
    # next run is submitted only when the parent asks for the next result, so the time of
    # each `next` is the whole cost of a run in the sweep (submit, run, result back).
    pool = LocalPool(1)
    results = pool.run(jobs(p, args.repeat + 1, args.duration))
    next(results)  # the worker's start and first run: paid once a sweep
    plain, swept, inside = [], [], []
    for i in range(args.repeat):
        t0 = time.perf_counter()
        Simulation(p).run(args.duration)
        plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        _, out = next(results)
        swept.append(time.perf_counter() - t0)
        inside.append(out['run_wall_time'])  # the worker's own run: model, run, guard
    pool.close()
    over_min = min(swept) / min(plain) - 1.0
    over_med = statistics.median(swept) / statistics.median(plain) - 1.0
    engine = statistics.median(s - w for s, w in zip(swept, inside))
    print(f'  one run in-process (Simulation, as uam batch): min {min(plain):.3f} s, median '
          f'{statistics.median(plain):.3f} s of {args.repeat}')
    print(f'  the same run through a sweep worker:           min {min(swept):.3f} s, median '
          f'{statistics.median(swept):.3f} s (pool start excluded: paid once a sweep)')
    print(f'  per-run overhead: {100 * over_min:+.1f} % on the minima, {100 * over_med:+.1f} % '
          f'on the medians (target <= {100 * TARGET_OVERHEAD:.0f} %: '
          f'{"met" if over_min <= TARGET_OVERHEAD else "NOT met"} on the minima); of it the '
          f'engine (submit, pickling, result back) {1e3 * engine:.1f} ms a run')
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, '-m', 'uam_tools.entry', 'batch', '--duration',
                            str(args.duration), '--json', '--out', str(Path(tmp) / 'b.csv')],
                           cwd=ROOT, capture_output=True, text=True,
                           env={**os.environ, 'PYTHONPATH': os.pathsep.join(sys.path[:2])})
        cmd = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f'bench_sweep: uam batch failed: {r.stderr.strip()}')
    sim_wall = json.loads(r.stdout)['wall_time']
    print(f'  `uam batch --json` end to end: {cmd:.3f} s ({sim_wall:.3f} s of it the run); '
          f'a sweep row takes {100 * (statistics.median(swept) / cmd - 1.0):+.1f} % against it')


if __name__ == '__main__':
    main()
