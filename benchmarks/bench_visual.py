"""What the visual topics cost the lockstep graph (issue 10), in one run.

    .venv/bin/python benchmarks/bench_visual.py [--duration 10] [--pairs 3] [--isolated]

Nominal helix, STWCA, physics and control 1 kHz, composed (default) or isolated, recorded
(the visual topics are made only when recorded or watched). Alternates runs with the
visual topics on (the default: /tf every control tick from the plant and the CLIK,
/tf_static and /robot_description once, the /uam/desired_path marker at 2 Hz) and off
(UAM_VISUAL=0), ``--pairs`` times, so that the machine's noise hits both alike, and prints
each run's real-time factor, the medians, the CPU time of the run's processes per tick,
and the difference. Target (issue 10): at most 5% apart.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_tools import bag, graph  # noqa: E402
from uam_tools.domains import allocate_domain_id  # noqa: E402

CONFIG = ROOT / 'config'
VISUAL = ('/tf', '/tf_static', '/robot_description', '/uam/desired_path')


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(tmp: Path, duration: float, visual: bool, isolated: bool) -> dict:
    """Return one recorded lockstep run's result, the visual topics on or off.

    The result has 'cpu_time' [s] of its processes and 'visual_messages' in its bag added.
    """
    path = tmp / f'run-{time.monotonic_ns()}.mcap'
    os.environ['UAM_VISUAL'] = '1' if visual else '0'
    try:
        with allocate_domain_id() as lease:
            cpu = _children_cpu()
            r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=duration,
                                progress=False, json_out=None, domain_id=lease.domain_id,
                                record=path, isolated=isolated)
            r['cpu_time'] = _children_cpu() - cpu
    finally:
        os.environ.pop('UAM_VISUAL', None)
    counts = bag.check(path).messages
    r['visual_messages'] = sum(counts.get(t, 0) for t in VISUAL)
    path.unlink()
    if r['status'] != 'ok':
        print(f'  warning: run {r["status"]}: {r["problems"]}')
    return r


def main(argv=None) -> int:
    """Measure and print the visual topics' cost (the module docstring's); return 0."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=10.0, help='s simulated per run')
    ap.add_argument('--pairs', type=int, default=3, help='runs with and without, alternated')
    ap.add_argument('--isolated', action='store_true', help='one process per node')
    args = ap.parse_args(argv)
    if args.duration <= 0 or args.pairs < 1:
        print('bench_visual: --duration must be > 0 and --pairs >= 1', file=sys.stderr)
        return 2
    ticks = int(round(args.duration * 1000))
    mode = 'isolated' if args.isolated else 'composed'
    print(f'{mode} lockstep, recorded, nominal helix STWCA, 1 kHz, {args.duration:g} s '
          f'simulated per run, {args.pairs} pairs')
    runs: dict[bool, list[dict]] = {True: [], False: []}
    with tempfile.TemporaryDirectory(prefix='uam-bench-visual-') as tmp:
        for i in range(args.pairs):
            for visual in ((True, False) if i % 2 == 0 else (False, True)):
                r = _run(Path(tmp), args.duration, visual, args.isolated)
                runs[visual].append(r)
                print(f'  visual {"on " if visual else "off"}: '
                      f'{r["real_time_factor"]:.3f}x real time, '
                      f'{r["visual_messages"]} visual messages in the bag', flush=True)
    med = {}
    for visual in (True, False):
        rs = runs[visual]
        med[visual] = statistics.median(r['real_time_factor'] for r in rs)
        cpu = statistics.median(r['cpu_time'] for r in rs) / ticks * 1e6
        each = ', '.join(f'{r["real_time_factor"]:.3f}' for r in rs)
        print(f'visual {"on " if visual else "off"}: median {med[visual]:.3f}x real time '
              f'(runs: {each}); CPU of its processes {cpu:.0f} us a tick')
    diff = med[True] / med[False] - 1.0
    print(f'real-time factor with the visual topics / without: {med[True] / med[False]:.3f} '
          f'({diff * 100:+.1f}%; target: within 5%)')
    # each pair's two runs ran back to back: their ratio is less at the mercy of a load
    # that changes over minutes than the medians are
    ratios = [on['real_time_factor'] / off['real_time_factor']
              for on, off in zip(runs[True], runs[False])]
    print(f'per pair, with / without: {", ".join(f"{x:.3f}" for x in ratios)}; median '
          f'{statistics.median(ratios):.3f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
