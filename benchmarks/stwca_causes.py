"""Issue 11, item 2: the candidate causes of STWCA's position loss, each switched on alone.

Prints first the split of the position error of the six baseline runs (item 1), then
the causes' table. Runs the paper's three scenarios for both controllers in batch mode
(in-process, the repository's config files, the paper's gains) once as they are and once
per cause with that cause's switch set, and prints one table (Markdown) with the
end-effector position and rotation RMSE, the UAV-position part of the position error
(uam_core.error_split) and the U2 input variation:

  a  control.thrust_filter            eq. 22 divides by a low-passed U1 (20 ms)
  b  clik.rate_filter                 the CLIK's J_beta term takes low-passed rates (20 ms)
  c  control.mass_model: uav          eqs. 22, 28 with the UAV's 2 kg, not 2.2 kg
  d  control.stwca.<loop>.epsilon     0.001 for roll, pitch, q1, q2 (STWCA only)
  e  control.pid.feedforward: full    reference accelerations and eqs. 31-33 in the PID

and two diagnostics that are not readings of the paper: d with the implicit
discretisation, and STWCA's inner loops under Table I's outer x/y gains (the README's
explanation of the position loss); and, for issue 11 item 3, the arm at rest horizontal
(arm.link_direction along x_B) instead of hanging. A cause that does not concern a
controller (d for PID, e for STWCA) reuses its baseline run and is marked "=". Usage:

    .venv/bin/python benchmarks/stwca_causes.py [--duration 30] [--jobs 2] [--json FILE]
        [--causes a,b,c,d,e]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ('uam_core',):
    sys.path.insert(0, str(ROOT / 'src' / pkg))

SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')
CONTROLLERS = ('stwca', 'pid')
FILTER = 0.02  # s: the time constant of the filters of causes a and b (as the
#                attitude reference filter's)
CAUSES = {
    'baseline': ('as configured', {}, CONTROLLERS),
    'a': (f'control.thrust_filter: {FILTER}', {'control.thrust_filter': FILTER}, CONTROLLERS),
    'b': (f'clik.rate_filter: {FILTER}', {'clik.rate_filter': FILTER}, CONTROLLERS),
    'c': ('control.mass_model: uav', {'control.mass_model': 'uav'}, CONTROLLERS),
    'd': ('epsilon 0.001 (roll, pitch, q1, q2)',
          {f'control.stwca.{lp}.epsilon': 0.001 for lp in ('roll', 'pitch', 'q1', 'q2')},
          ('stwca',)),
    'e': ('control.pid.feedforward: full', {'control.pid.feedforward': 'full'}, ('pid',)),
    # Diagnostics beside the five causes (not readings of the paper):
    'd-implicit': ('epsilon 0.001 with discretisation: implicit',
                   {**{f'control.stwca.{lp}.epsilon': 0.001
                       for lp in ('roll', 'pitch', 'q1', 'q2')},
                    'control.stwca.discretisation': 'implicit'}, ('stwca',)),
    'outer-table-I': ("STWCA inner loops with Table I's outer x/y gains (7.5, 6.42, 2.19)",
                      {f'control.outer.{ax}.{g}': v for ax in 'xy'
                       for g, v in (('kp', 7.5), ('ki', 6.42), ('kd', 2.19))}, ('stwca',)),
    # Issue 11 item 3: the arm at rest horizontal (links along x_B) instead of hanging.
    'arm-horizontal': ('arm.link_direction: [1.0, 0.0, 0.0] (arm horizontal at rest)',
                       {'arm.link_direction': (1.0, 0.0, 0.0)}, CONTROLLERS),
}


def run_one(job) -> dict:
    """One batch run: (cause, scenario, controller, duration) -> its figures."""
    import numpy as np

    from uam_core import error_split, params
    from uam_core.schedule import Simulation
    cause, scen, ctrl, duration = job
    p = params.load(params.config_files(ROOT / 'config', scen, ctrl))
    overrides = CAUSES[cause][1]
    unknown = set(overrides) - set(p)
    if unknown:
        raise KeyError(f'{cause}: {", ".join(sorted(unknown))} not in the loaded parameters')
    p.update(overrides)
    sim = Simulation(p)
    start = time.perf_counter()
    m = sim.run(duration)
    a = sim.trace.arrays()
    parts = error_split.split_position_error(
        sim.kin, a['q'], error_split.reference_configuration(a['q'], a['zeta_r']),
        a['kappa_d'][:, :3])
    s = error_split.summarise(parts)
    # the UAV-position part before and after t = 10 s (start-up and ramp, then steady)
    t, pos = a['t'], parts['uav_position']
    early = t < 10.0
    s['uav_position_rms_early_late'] = [
        float(np.sqrt(np.mean(np.sum(pos[m] ** 2, axis=1)))) if m.any() else float('nan')
        for m in (early, ~early)]
    return {'cause': cause, 'scenario': scen, 'controller': ctrl,
            'pos_rmse': m['pos_rmse'], 'rot_rmse': m['rot_rmse'],
            'uav_position_rms': s['rms']['uav_position'], 'joints_rms': s['rms']['joints'],
            'relative_residual': s['relative_residual'],
            'variation_U2': m['variation']['U2'], 'variation_tau1': m['variation']['tau1'],
            'variation': m['variation'], 'error_split': s, 'wall': time.perf_counter() - start}


def table(rows: dict, chosen) -> str:
    """Markdown: one row per cause and scenario, both controllers side by side."""
    out = ['| cause | setting | scenario | pos RMSE STWCA / PID [m] | rot RMSE STWCA / PID '
           '[rad] | UAV-position part STWCA / PID [m] | U2 variation STWCA / PID |',
           '|---|---|---|---|---|---|---|']
    for cause in chosen:
        setting, _, ctrls = CAUSES[cause]
        for scen in SCENARIOS:
            cells = []
            for key, fmt in (('pos_rmse', '{:.4f}'), ('rot_rmse', '{:.3g}'),
                             ('uav_position_rms', '{:.4f}'), ('variation_U2', '{:.3g}')):
                pair = []
                for ctrl in CONTROLLERS:
                    if ctrl in ctrls:
                        pair.append(fmt.format(rows[cause, scen, ctrl][key]))
                    else:
                        pair.append('=')
                cells.append(' / '.join(pair))
            out.append(f'| {cause} | {setting} | {scen} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(out)


def split_table(rows: dict) -> str:
    """Markdown: the error split of each baseline run (RMS [m], share of the MSE)."""
    out = ['| scenario | controller | total RMS [m] | UAV position: RMS (x/y, z) / share | '
           'UAV position RMS t < 10 s, t >= 10 s | UAV attitude | joint angles | '
           'CLIK reference | residual | relative residual |',
           '|---|---|---|---|---|---|---|---|---|---|']
    for scen in SCENARIOS:
        for ctrl in CONTROLLERS:
            s = rows['baseline', scen, ctrl]['error_split']
            rms, share = s['rms'], s['share']

            def cell(part):
                return f'{rms[part]:.3g} / {share[part]:.1%}'
            out.append(f"| {scen} | {ctrl} | {rms['total']:.4f} | {rms['uav_position']:.4f} "
                       f"({s['uav_position_rms']['xy']:.4f}, {s['uav_position_rms']['z']:.2g})"
                       f" / {share['uav_position']:.1%} | "
                       f"{s['uav_position_rms_early_late'][0]:.4f}, "
                       f"{s['uav_position_rms_early_late'][1]:.4f} | {cell('uav_attitude')} | "
                       f"{cell('joints')} | {cell('reference')} | {cell('residual')} | "
                       f"{s['relative_residual']:.2e} |")
    return '\n'.join(out)


def main(argv=None) -> int:
    """Run the baseline and the causes, print the tables; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=30.0, help='seconds per run (30)')
    ap.add_argument('--jobs', type=int, default=1, help='runs in parallel (1)')
    ap.add_argument('--json', metavar='FILE', help='also write every figure as JSON here')
    ap.add_argument('--causes', default=','.join(CAUSES),
                    help='comma-separated subset of ' + ','.join(CAUSES) + ' (default all)')
    args = ap.parse_args(argv)
    chosen = ['baseline'] + [c for c in args.causes.split(',') if c and c != 'baseline']
    bad = [c for c in chosen if c not in CAUSES]
    if not args.duration > 0 or args.jobs < 1 or bad:
        print(f'stwca_causes.py: error: --duration must be > 0, --jobs >= 1 and --causes among '
              f'{",".join(CAUSES)}{f" (not {bad[0]})" if bad else ""}', file=sys.stderr)
        return 2
    jobs = [(cause, scen, ctrl, args.duration) for cause in chosen
            for scen in SCENARIOS for ctrl in CAUSES[cause][2]]
    start = time.perf_counter()
    if args.jobs == 1:
        results = [run_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            results = list(pool.map(run_one, jobs))
    rows = {(r['cause'], r['scenario'], r['controller']): r for r in results}
    print(split_table(rows) + '\n')
    print(table(rows, chosen))
    worst = max(r['relative_residual'] for r in results)
    print(f'\n{len(jobs)} batch runs of {args.duration:g} s in {time.perf_counter() - start:.0f}'
          f' s wall; largest relative residual of the error split {worst:.2%}')
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
