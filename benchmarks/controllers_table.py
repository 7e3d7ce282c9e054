"""Issue 11: the three controllers on the three trajectories and the three scenarios.

Batch mode (in-process; the node graph flies the same numbers: tests/test_composed.py,
tests/test_trajectories.py), 1 kHz physics and control, the repository's config files
(config/trajectories/<name>.yaml for the trajectory). Prints one Markdown table: for each
trajectory and scenario, each controller's end-effector position and rotation RMSE and the
total variation of each input (U1..U4, tau1, tau2), then implicit_stw's checks against
issue 11's targets: position below PID's, rotation at or below STWCA's, every input's
variation at most twice PID's. Usage:

    .venv/bin/python benchmarks/controllers_table.py [--duration 30] [--jobs 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'uam_core'))

TRAJECTORIES = ('helix', 'lemniscate', 'pick_and_place')
SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')
CONTROLLERS = ('stwca', 'pid', 'implicit_stw')
INPUTS = ('U1', 'U2', 'U3', 'U4', 'tau1', 'tau2')


def run_one(job) -> tuple:
    """One batch run: (trajectory, scenario, controller, duration [s]) -> its metrics."""
    from uam_core import params
    from uam_core.schedule import Simulation
    traj, scen, ctrl, duration = job
    p = params.load(params.config_files(ROOT / 'config', scen, ctrl, traj))
    return job[:3], Simulation(p).run(duration)


def table(results: dict) -> str:
    """The Markdown table of ``results`` {(trajectory, scenario, controller): metrics}."""
    head = ('| trajectory | scenario | controller | pos RMSE [m] | rot RMSE [rad] | '
            + ' | '.join(f'{n} var.' for n in INPUTS) + ' | targets (implicit_stw) |')
    rows = [head, '|' + '---|' * (6 + len(INPUTS))]
    for traj in TRAJECTORIES:
        for scen in SCENARIOS:
            pid = results[traj, scen, 'pid']
            stwca = results[traj, scen, 'stwca']
            for ctrl in CONTROLLERS:
                m = results[traj, scen, ctrl]
                verdict = ''
                if ctrl == 'implicit_stw':
                    ratios = {n: m['variation'][n] / pid['variation'][n] for n in INPUTS}
                    over = [f'{n} {r:.2f}x' for n, r in ratios.items() if r > 2.0]
                    verdict = '; '.join((
                        f"pos {'<' if m['pos_rmse'] < pid['pos_rmse'] else '>='} PID",
                        f"rot {'<=' if m['rot_rmse'] <= stwca['rot_rmse'] else '>'} STWCA",
                        f'variation max {max(ratios.values()):.2f}x PID'
                        + (f" (over 2x: {', '.join(over)})" if over else '')))
                rows.append(f"| {traj} | {scen} | {ctrl} | {m['pos_rmse']:.4f} | "
                            f"{m['rot_rmse']:.3g} | "
                            + ' | '.join(f"{m['variation'][n]:.3g}" for n in INPUTS)
                            + f' | {verdict} |')
    return '\n'.join(rows)


def main(argv=None) -> int:
    """Run the 27 cases and print the table (``--json FILE``: every figure too)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0, help='simulated seconds per run')
    ap.add_argument('--jobs', type=int, default=2, help='runs side by side')
    ap.add_argument('--json', help='also write every run\'s metrics to this file')
    args = ap.parse_args(argv)
    jobs = [(t, s, c, args.duration) for t in TRAJECTORIES for s in SCENARIOS
            for c in CONTROLLERS]
    with ProcessPoolExecutor(max(1, args.jobs)) as ex:
        results = dict(ex.map(run_one, jobs))
    print(f'{args.duration:g} s batch runs, 1 kHz physics and control\n')
    print(table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(
            [{'trajectory': t, 'scenario': s, 'controller': c, **m}
             for (t, s, c), m in results.items()], indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
