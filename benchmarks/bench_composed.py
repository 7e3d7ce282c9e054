"""The graph's speed in its two process modes, against batch mode (issue 8), in one run.

    .venv/bin/python benchmarks/bench_composed.py [--duration 10] [--pairs 2] [--skip-stop]

Nominal helix, STWCA (and PID for real time), physics and control 1 kHz (config/mission.yaml).
Prints, each measured in this one run so that machine noise hits all of them:

1. batch mode's tick cost (``Simulation.run``: plant, CLIK, both controllers, no bag);
2. composed lockstep (the default: one uam_container process) unrecorded and recorded,
   alternated ``--pairs`` times: real-time factor, tick cost, tick cost / batch tick cost,
   and the recording overhead (recorded wall / unrecorded wall - 1);
3. isolated lockstep (one process per node), unrecorded: real-time factor;
4. composed real time at --rtf 1.0, both controllers: command latency p50 / p99 / max
   against half a tick, missed and failsafe ticks, RMSE against the lockstep run;
5. how long `uam run` takes to end after SIGINT and after SIGTERM, in both modes.

Beside wall time, the CPU time of the run's processes per tick (the container, or the four
node processes, and the recorder when recorded; start-up included), against batch mode's:
a shared machine's load stretches wall time far more than CPU time.

Targets (issue 8): composed recorded >= 3x real time, tick cost <= 2x batch's; isolated
>= 1.2x; recording overhead <= 10%; real time p99 latency < 0.5 ms, RMSE within 10% of
lockstep; a signal ends the run within 2 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools import graph  # noqa: E402
from uam_tools.domains import allocate_domain_id  # noqa: E402

CONFIG = ROOT / 'config'


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _batch(controller: str, duration: float) -> dict:
    p = params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', controller)))
    cpu = time.process_time()
    r = Simulation(p).run(duration)
    r['cpu_time'] = time.process_time() - cpu
    return r


def _graph(tmp: Path, duration: float, controller='stwca', record=False, **kw) -> dict:
    bag = None
    if record:
        bag = tmp / f'run-{time.monotonic_ns()}.mcap'
    with allocate_domain_id() as lease:
        cpu = _children_cpu()
        r = graph.run_graph(CONFIG, 'nominal', controller, duration=duration, progress=False,
                            json_out=None, domain_id=lease.domain_id, record=bag, **kw)
        # CPU seconds of the run's processes (the graph's, and the recorder's when recorded):
        # less at the mercy of a loaded machine than wall time
        r['cpu_time'] = _children_cpu() - cpu
    if bag is not None:
        lost = {t: n - r['recorded'].get(t, 0) for t, n in r['published'].items()
                if n != r['recorded'].get(t, 0)}
        if lost:
            print(f'  warning: messages missing from the bag: {lost}')
        bag.unlink()
    return r


def _stop_time(tmp: Path, sig, isolated: bool) -> float:
    """Seconds from `sig` to the exit of `uam run` (recorded, ticking)."""
    logs = tmp / f'stop-{time.monotonic_ns()}'
    argv = [str(ROOT / '.venv' / 'bin' / 'uam'), 'run', '--duration', '120', '--no-progress',
            '--record', str(logs / 'run.mcap'), '--out', str(logs / 'run.csv'),
            '--log-dir', str(logs)]
    if isolated:
        argv.append('--isolated')
    driver = logs / ('sim_node.log' if isolated else 'uam_container.log')
    with allocate_domain_id() as lease:
        proc = subprocess.Popen(argv, env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain_id)),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (
                    driver.exists() and 'tick 0 answered' in driver.read_text(errors='replace')):
                time.sleep(0.1)
            time.sleep(1.0)
            t0 = time.monotonic()
            proc.send_signal(sig)
            proc.wait(60)
            return time.monotonic() - t0
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def main(argv=None) -> int:
    """Run every measurement of the module docstring and print it; return 0.

    :param argv: the command line (None: sys.argv).
    """
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--pairs', type=int, default=2)
    ap.add_argument('--skip-stop', action='store_true', help='skip the signal timings')
    args = ap.parse_args(argv)
    d = args.duration
    ticks = int(round(d * 1000))
    us = lambda r: r['wall_time'] / ticks * 1e6  # noqa: E731 - wall per tick

    print(f'nominal helix, physics and control 1 kHz, {d:g} s simulated per run')
    with tempfile.TemporaryDirectory(prefix='uam-bench-') as tmp:
        tmp = Path(tmp)
        b = _batch('stwca', d)
        batch_us = us(b)
        batch_cpu = b['cpu_time'] / ticks * 1e6
        print(f'batch (in-process):          {b["real_time_factor"]:5.2f}x real time, '
              f'{batch_us:6.0f} us a tick; CPU {batch_cpu:.0f} us a tick')
        plain, rec = [], []
        for _ in range(args.pairs):
            plain.append(_graph(tmp, d))
            rec.append(_graph(tmp, d, record=True))
        for name, runs in (('composed, unrecorded', plain), ('composed, recorded', rec)):
            w = statistics.median(us(r) for r in runs)
            rtfs = ', '.join(f'{r["real_time_factor"]:.2f}' for r in runs)
            cpu = statistics.median(r['cpu_time'] for r in runs) / ticks * 1e6
            print(f'{name + ":":28s} {1e6 / w / 1000:5.2f}x real time, {w:6.0f} us a tick, '
                  f'{w / batch_us:4.2f}x batch\'s tick   (runs: {rtfs}); CPU of its '
                  f'processes {cpu:.0f} us a tick, {cpu / batch_cpu:.2f}x batch\'s')
        over = statistics.median(r['wall_time'] for r in rec) / \
            statistics.median(r['wall_time'] for r in plain) - 1
        total = statistics.median(r['total_wall_time'] for r in rec) / \
            statistics.median(r['total_wall_time'] for r in plain) - 1
        print(f'recording overhead (composed): {over * 100:+.1f}% on the ticks, '
              f'{total * 100:+.1f}% on the whole `uam run` (start-up, the recorder\'s last '
              f'messages; median of {args.pairs} pairs)')
        iso = _graph(tmp, d, isolated=True)
        print(f'{"isolated, unrecorded:":28s} {iso["real_time_factor"]:5.2f}x real time, '
              f'{us(iso):6.0f} us a tick, {us(iso) / batch_us:4.2f}x batch\'s tick; CPU of '
              f'its processes {iso["cpu_time"] / ticks * 1e6:.0f} us a tick')
        for ctrl in ('stwca', 'pid'):
            lock = _batch(ctrl, d)
            rt = _graph(tmp, d, controller=ctrl, lockstep=False)
            lat = rt['command_latency_ms']
            dpos = rt['pos_rmse'] / lock['pos_rmse'] - 1
            drot = rt['rot_rmse'] / lock['rot_rmse'] - 1
            print(f'real time --rtf 1.0, {ctrl:5s}:   latency p50 {lat["p50"]:.3f} ms, p99 '
                  f'{lat["p99"]:.3f} ms, max {lat["max"]:.3f} ms (half a tick: 0.5 ms); '
                  f'missed ticks {rt["missed_ticks"]}, failsafe ticks {rt["failsafe_ticks"]}; '
                  f'RMSE vs lockstep: position {dpos * 100:+.1f}%, rotation {drot * 100:+.1f}%'
                  f'; achieved {rt["real_time_factor"]:.3f}x')
        if not args.skip_stop:
            for isolated in (False, True):
                for sig in (signal.SIGINT, signal.SIGTERM):
                    t = _stop_time(tmp, sig, isolated)
                    print(f'{"isolated" if isolated else "composed"}: uam run ended '
                          f'{t:.2f} s after {signal.Signals(sig).name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
