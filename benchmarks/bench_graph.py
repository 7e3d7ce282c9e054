"""Lockstep real-time factor of the isolated graph, with the per-tick latency by hop.

The isolated graph: `uam run --isolated`, one process per node (benchmarks/bench_composed.py:
the composed graph).

    .venv/bin/python benchmarks/bench_graph.py [--duration 10] [--physics 1000] [--control 500]
                                               [--scenario nominal] [--controller stwca]

Runs `uam run` (uam_tools.graph.run_graph) on the nominal helix with the rates overridden by
an extra params file in a temporary folder (physics 1 kHz, control 500 Hz by default), every
node writing its per-tick wall times (CLOCK_MONOTONIC, comparable across processes). Prints
the real-time factor and, per tick, the median / 95th percentile of each hop:

  sim -> clik          state published by the plant .. CLIK has clock + state of t_k
  clik compute         CLIK step and publishing the references
  clik -> controllers  references published .. the later controller has all its inputs
  controllers compute  controller step and publishing the command (the later controller)
  controllers -> sim   the later command published .. the plant has both commands
  sim step             set commands, n RK4 steps, publishing the next state

and, for scale, the round trip of an Odometry as bytes (as the nodes send it) between two
bare rclpy processes with the same executor (--no-ping to skip; benchmarks/bench_wire.py):
the floor of one hop on this machine.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'uam_tools'))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'uam_core'))

from uam_tools import graph  # noqa: E402
from bench_wire import round_trips  # noqa: E402


def _load(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def hops(files: dict) -> dict[str, np.ndarray]:
    """Per-tick durations [ms] of each hop, over the ticks every node recorded."""
    sim, clik = _load(files['sim_node']), _load(files['clik_node'])
    quad, arm = _load(files['quad_controller']), _load(files['arm_controller'])
    n = int(min(sim['k'].max(), clik['k'].max(), quad['k'].max(), arm['k'].max()))
    ticks = np.arange(1, n)  # skip tick 0 (start-up, first callbacks)

    def by_k(d, name):
        out = np.full(n + 1, np.nan)
        k = d['k'].astype(int)
        m = k <= n
        out[k[m]] = d[name][m]
        return out[ticks]

    s_pub, s_cmd = by_k(sim, 'published'), by_k(sim, 'commands')
    c_ready, c_done = by_k(clik, 'ready'), by_k(clik, 'done')
    q_ready, q_done = by_k(quad, 'ready'), by_k(quad, 'done')
    a_ready, a_done = by_k(arm, 'ready'), by_k(arm, 'done')
    ctrl_ready = np.maximum(q_ready, a_ready)
    ctrl_done = np.maximum(q_done, a_done)
    s_pub_next = by_k(sim, 'published')[1:]
    ms = 1e3
    out = {
        'sim -> clik': (c_ready - s_pub) * ms,
        'clik compute': (c_done - c_ready) * ms,
        'clik -> controllers': (ctrl_ready - c_done) * ms,
        'controllers compute': (ctrl_done - ctrl_ready) * ms,
        'controllers -> sim': (s_cmd - ctrl_done) * ms,
        'sim step': np.append((s_pub_next - s_cmd[:-1]) * ms, np.nan),
        'tick (wall)': np.append(np.diff(s_pub) * ms, np.nan),
    }
    return out


def main(argv=None) -> int:
    """Run the isolated graph with per-tick timing and print its hops; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--physics', type=float, default=1000.0)
    ap.add_argument('--control', type=float, default=500.0)
    ap.add_argument('--scenario', default='nominal')
    ap.add_argument('--controller', default='stwca')
    ap.add_argument('--no-ping', action='store_true', help='skip the bare round-trip figure')
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='uam-bench-') as tmp:
        extra = Path(tmp) / 'rates.yaml'
        extra.write_text('/**:\n  ros__parameters:\n    rates:\n'
                         f'      physics: {args.physics!r}\n      control: {args.control!r}\n')
        r = graph.run_graph(graph.DEFAULT_CONFIG, args.scenario, args.controller,
                            duration=args.duration, extra_params=[extra], progress=False,
                            timing=True, log_dir=Path(tmp) / 'run', json_out=None,
                            isolated=True)  # hops between processes (composed: nested calls)
        h = hops(r['timing_files'])
        # the same blocks in one process, for reference (uam batch)
        from uam_core import params as params_mod
        from uam_core.schedule import Simulation
        p = params_mod.load(list(params_mod.config_files(graph.DEFAULT_CONFIG, args.scenario,
                                                         args.controller)) + [extra])
        batch = Simulation(p).run(args.duration)
    tick_ms = 1e3 / args.control
    print(f'graph, lockstep, {args.scenario}/{args.controller}: physics {args.physics:g} Hz, '
          f'control {args.control:g} Hz ({tick_ms:g} ms per tick), {args.duration:g} s simulated')
    print(f'  real-time factor {r["real_time_factor"]:.2f}  ({r["wall_time"]:.2f} s wall, '
          f'{r["steps_per_second"]:.0f} physics steps/s; start-up {r["startup_time"]:.2f} s, '
          f'total {r["total_wall_time"]:.2f} s)')
    print(f'  {"hop":22s} {"median ms":>10s} {"p95 ms":>10s} {"mean ms":>10s}')
    for name, v in h.items():
        v = v[np.isfinite(v)]
        print(f'  {name:22s} {np.median(v):10.3f} {np.percentile(v, 95):10.3f} '
              f'{v.mean():10.3f}')
    print(f'  position RMSE {r["pos_rmse"]:.6g} m, rotation RMSE {r["rot_rmse"]:.6g} rad '
          f'(batch: {batch["pos_rmse"]:.6g} m, {batch["rot_rmse"]:.6g} rad)')
    print(f'  batch mode, same config, one process: real-time factor '
          f'{batch["real_time_factor"]:.2f}')
    if not args.no_ping:
        with graph.allocate_domain_id() as lease:
            pp = round_trips(lease.domain_id, raw=True, rounds=2000)
        if pp:
            print(f'  bare rclpy round trip of an Odometry as bytes between two processes '
                  f'(EventsExecutor): median {pp["median_us"] / 1e3:.3f} ms, p95 '
                  f'{pp["p95_us"] / 1e3:.3f} ms, {pp["cpu_us"] / 1e3:.3f} ms CPU per round '
                  f'trip on the pinging side')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
