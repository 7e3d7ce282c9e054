"""What a graph run produced: the nodes' trace files as a RunData, its metrics, the summary.

The metrics are computed from the trajectory the sim node integrated (its ``trace_file``)
with uam_core's definitions, exactly as ``Simulation.result`` does for a batch run, so the
orchestrator needs no rclpy and no subscription that could miss a message.
"""

from __future__ import annotations

import json

import numpy as np



def load_trace(path) -> dict:
    """An .npz the sim node (or the CLIK node) wrote, as a dict of arrays (+ meta)."""
    with np.load(path) as d:
        out = {k: d[k] for k in d.files}
    for key in ('meta', 'inputs'):
        if key in out:
            out[key] = json.loads(str(out[key]))
    return out

def _by_tick(n: int, part: dict | None, key: str, width: int) -> np.ndarray:
    """A node's per-tick column placed on the sim node's ticks (NaN where it has none)."""
    out = np.full((n, width), np.nan)
    if part is None or key not in part or len(part['k']) == 0:
        return out
    ks = part['k'].astype(int)
    inside = (ks >= 0) & (ks < n)
    out[ks[inside]] = np.asarray(part[key], dtype=float).reshape(len(ks), width)[inside]
    return out

def run_data(p: dict, trace: dict, clik: dict, quad: dict | None = None,
             arm: dict | None = None):
    """The run as a uam_tools.runs.RunData (what batch mode gives: CSV, plots, metrics).

    trace: the sim node's (state at each tick, applied inputs); clik: the CLIK node's
    (kappa_d and zeta_r of each tick, exactly as computed); quad, arm: the controllers'
    (K1, K2 of each loop). Ticks a node did not compute (real-time mode can skip some)
    hold NaN.
    """
    from uam_core.kinematics import Kinematics
    from uam_core.model import PhysicalParams, UamModel

    from .runs import RunData

    kin = Kinematics(UamModel(PhysicalParams.from_params(p)))
    q = trace['q']
    n = len(q)
    ee_pos, ee_rot = np.zeros((n, 3)), np.zeros((n, 3, 3))
    for i in range(n):
        ee_pos[i], ee_rot[i] = kin.ee_pose(q[i])
    gains = np.hstack((_by_tick(n, quad, 'gains', 8), _by_tick(n, arm, 'gains', 4)))
    # the same columns as uam_tools.runs.from_simulation gives for a batch run
    return RunData(p['scenario.name'], p['control.law'], trace['t'], ee_pos, ee_rot,
                   _by_tick(n, clik, 'kappa_d', 6), trace['wrench_cmd'], trace['effort'],
                   {'q': q, 'v': trace['v'], 'zeta_r': _by_tick(n, clik, 'zeta_r', 6),
                    'wrench_applied': trace['wrench'], 'rotor_speeds': trace['rotor_speeds'],
                    'gains': gains})

def trace_metrics(trace: dict, p: dict, clik: dict, run=None) -> dict:
    """The keys of ``uam_core.schedule.Simulation.result``, computed the same way.

    Ticks without kappa_d are left out of the tracking errors and counted in
    'kappa_d_missing'.
    """
    from uam_core.schedule import run_result

    run = run_data(p, trace, clik) if run is None else run
    meta = trace['meta']
    n = len(run.t)
    kd = run.kappa_d
    have = np.isfinite(kd).all(axis=1) if n else np.zeros(0, dtype=bool)
    out, _, _ = run_result(p, kd[have], run.ee_pos[have], run.ee_rot[have],
                           trace['wrench_cmd'], trace['effort'],
                           meta['sim_time'], meta['steps'], meta['wall_time'])
    out['mode'] = 'graph-lockstep' if meta['lockstep'] else 'graph-realtime'
    out['startup_time'] = meta['startup_time']
    out['rejected_commands'] = {'wrench': meta['rejected_wrench'],
                                'effort': meta['rejected_effort']}
    if n - int(have.sum()):
        out['kappa_d_missing'] = int(n - have.sum())
    if not meta['lockstep']:
        out['failsafe_ticks'] = meta['failsafe_ticks']
        out['missed_ticks'] = meta.get('missed_ticks', 0)
        out['command_latency_ms'] = {k[len('latency_'):-3]: v for k, v in meta.items()
                                     if k.startswith('latency_') and k.endswith('_ms')}
        out['command_latency_ms']['samples'] = meta.get('latency_samples', 0)
        out['control_period_ms'] = meta['tc'] * 1e3
    return out


def format_metrics(m: dict) -> str:
    lines = [f"scenario {m['scenario']}, controller {m['controller']}, plant {m.get('plant', '?')}",
             f"  end-effector position RMSE  {m['pos_rmse']:.6g} m   (max {m['pos_max']:.4g})",
             f"  end-effector rotation RMSE  {m['rot_rmse']:.6g} rad (max {m['rot_max']:.4g})",
             '  input total variation       ' + ', '.join(
                 f'{k} {v:.4g}' for k, v in m['variation'].items())]
    if 'wall_time' in m:
        lines.append(f"  {m['sim_time']:.3f} s simulated in {m['wall_time']:.3f} s wall: "
                     f"{m['steps_per_second']:.0f} steps/s, {m['real_time_factor']:.1f}x real time")
    return '\n'.join(lines)


def print_result(result: dict, json_out: bool | None) -> None:
    if json_out is None:
        return
    if json_out:
        print(json.dumps(result), flush=True)
        return
    r = result
    lines = [format_metrics(r) + f'  ({r["mode"]}, start-up {r["startup_time"]:.2f} s)']
    rej = r['rejected_commands']
    if rej['wrench'] or rej['effort']:
        lines.append(f'  rejected commands: wrench {rej["wrench"]}, effort {rej["effort"]}')
    for node, c in r.get('skipped_inputs', {}).items():
        lines.append(f'  {node} skipped inputs: {c["dropped_ticks"]} ticks overtaken, '
                     f'{c["off_grid"]} messages off the tick grid, {c["malformed"]} malformed')
    lat = r.get('command_latency_ms')
    if lat and lat.get('samples'):
        lines.append(f'  command latency {lat["p50"]:.3f} ms p50, {lat["p99"]:.3f} ms p99, '
                     f'{lat["max"]:.3f} ms max, jitter {lat["jitter"]:.3f} ms; missed ticks '
                     f'{r.get("missed_ticks", 0)}, failsafe ticks {r["failsafe_ticks"]}')
        # latency is wall time; a control period lasts tc / (real-time factor) of it
        wall_period = r['control_period_ms'] / max(r['real_time_factor'], 1e-9)
        late = lat['mean'] / wall_period
        if late > 0.5:  # the commands the plant holds are this many ticks old
            lines.append(f'  warning: commands arrive {late:.1f} control periods after their '
                         f'state on average; the graph does not keep up at this real-time '
                         f'factor and control rate (lower --rtf or rates.control)')
    if 'time_series' in r:
        lines.append(f'  time series: {r["time_series"]}')
    if 'bag' in r:
        lost = {t: n - r['recorded'].get(t, 0) for t, n in r['published'].items()
                if n != r['recorded'].get(t, 0)}
        lines.append(f'  recorded: {r["bag"]} ({sum(r["recorded"].values())} messages'
                     + (f'; MISSING {lost})' if lost else ', all that was published)'))
    print('\n'.join(lines), flush=True)
