"""Recording cost and analysis speed (issue 4).

1. Lockstep graph runs of the nominal helix with and without the recorder, alternated in
   one session so machine noise hits both; prints the wall times and their ratio (target:
   recording adds at most 10%).
2. Offline analysis of a 30 s run (recorded in batch mode, the same topics and types):
   prints the time `uam analyze` needs (target: under 2 s).

    .venv/bin/python benchmarks/bench_record.py [--duration 5] [--pairs 2]
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / 'uam_core'), str(ROOT / 'src' / 'uam_tools')]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_core import params  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools import graph  # noqa: E402
from uam_tools.analysis import metrics_of  # noqa: E402
from uam_tools.batch_bag import record_batch  # noqa: E402


def graph_wall(duration, record):
    """Return the wall time [s] of a lockstep graph run of ``duration`` s, recorded or not."""
    with graph.allocate_domain_id() as lease:
        r = graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=duration,
                            json_out=None, progress=False, domain_id=lease.domain_id,
                            record=record)
    return r['wall_time']


def main():
    """Measure and print the recording overhead (the module docstring's)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=5.0)
    ap.add_argument('--pairs', type=int, default=2)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='uam-bench-'))
    plain, rec = [], []
    for i in range(args.pairs):
        plain.append(graph_wall(args.duration, None))
        rec.append(graph_wall(args.duration, tmp / f'r{i}.mcap'))
    mp, mr = statistics.median(plain), statistics.median(rec)
    print(f'lockstep graph, nominal helix, {args.duration:g} s sim, {args.pairs} pairs')
    print(f'  without recorder  {", ".join(f"{w:.2f}" for w in plain)} s wall (median {mp:.2f})')
    print(f'  with recorder     {", ".join(f"{w:.2f}" for w in rec)} s wall (median {mr:.2f})')
    print(f'  recording adds    {100 * (mr / mp - 1):+.1f}%   (target at most +10%)')

    p = params.load(params.config_files(ROOT / 'config', 'nominal', 'stwca'))
    sim = Simulation(p)
    bag_path = tmp / 'batch30.mcap'
    rec_ = record_batch(sim, bag_path)
    sim.run(30.0)
    rec_.close()
    t0 = time.perf_counter()
    m = metrics_of(bag_path)
    dt = time.perf_counter() - t0
    print(f'analysis of a 30 s run ({bag_path.stat().st_size / 1e6:.1f} MB, {m["samples"]} '
          f'samples): {dt:.2f} s   (target under 2 s)')


if __name__ == '__main__':
    main()
