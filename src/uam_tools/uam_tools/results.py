"""What a graph run produced: the nodes' trace files as a RunData, its metrics, the summary.

The metrics are computed from the trajectory the sim node integrated (its ``trace_file``)
with uam_core's definitions, exactly as ``Simulation.result`` does for a batch run, so the
orchestrator needs no rclpy and no subscription that could miss a message.
"""

from __future__ import annotations

import json

import numpy as np


def load_trace(path) -> dict:
    """Return an .npz the sim node (or the CLIK node) wrote, as a dict of arrays.

    :param path: the file.
    :return: {name: array}, with ``meta`` and ``inputs`` decoded from JSON.
    :raises OSError: if it cannot be read.
    """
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
    """Return the run as a uam_tools.runs.RunData (what batch mode gives: CSV, plots, metrics).

    Ticks a node did not compute (real-time mode can skip some) hold NaN.

    :param p: the run's parameters.
    :param trace: the sim node's trace (state at each tick, applied inputs).
    :param clik: the CLIK node's (kappa_d and zeta_r of each tick, exactly as computed).
    :param quad: the quadrotor controller's (K1, K2 of each loop; None: not kept).
    :param arm: the arm controller's, as ``quad``.
    :return: the run.
    """
    from uam_core.kinematics import Kinematics
    from uam_core.model import UamModel
    from uam_core.physical import PhysicalParams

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
    """Return the keys of ``uam_core.schedule.Simulation.result``, computed the same way.

    Ticks without kappa_d are left out of the tracking errors and counted in
    'kappa_d_missing'.

    :param trace: the sim node's trace; ``clik`` the CLIK node's.
    :param p: the run's parameters.
    :param run: the run's RunData when already built (:func:`run_data`).
    :return: the metrics and timing.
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
    # ticks whose state the plant published again, unanswered after resend_period (their
    # messages are in a bag twice, with the same stamp: uam analyze keys them by stamp)
    out['resends'] = meta.get('resends', 0)
    out['rejected_commands'] = {'wrench': meta['rejected_wrench'],
                                'effort': meta['rejected_effort']}
    if meta.get('foreign_publishers'):
        out['foreign_publishers'] = meta['foreign_publishers']
        out['foreign_kept_out'] = bool(meta.get('foreign_kept_out'))
    if n - int(have.sum()):
        out['kappa_d_missing'] = int(n - have.sum())
    if not meta['lockstep']:
        out['failsafe_ticks'] = meta['failsafe_ticks']
        out['failsafe_ticks_by_channel'] = {
            'wrench': meta.get('failsafe_ticks_wrench', 0),
            'effort': meta.get('failsafe_ticks_effort', 0)}
        out['missed_ticks'] = meta.get('missed_ticks', 0)
        out['commands_received'] = {'wrench': meta.get('received_wrench', 0),
                                    'effort': meta.get('received_effort', 0)}
        out['command_latency_ms'] = {k[len('latency_'):-3]: v for k, v in meta.items()
                                     if k.startswith('latency_') and k.endswith('_ms')}
        out['command_latency_ms']['samples'] = meta.get('latency_samples', 0)
        out['control_period_ms'] = meta['tc'] * 1e3
        out['target_real_time_factor'] = meta.get('target_real_time_factor', 1.0)
        out['ticks'] = int(meta.get('ticks_done', n))
    return out


def lost_line(lost: dict) -> str:
    """Return one line for the topics whose recorded and published counts differ.

    :param lost: {topic: (recorded, published)}.
    :return: the line.
    """
    recorded = sum(r for r, _ in lost.values())
    published = sum(n for _, n in lost.values())
    return (f'recorded {recorded} of {published} messages on ' + ', '.join(
        f'{t} ({r} of {n})' for t, (r, n) in sorted(lost.items())))


def bag_status(status_file, counts: dict, unreadable: dict) -> dict:
    """Return the recorder's ``uam_run_status`` metadata.

    The recorder's ``uam_run_status`` metadata: ``complete`` 'true' or 'false' and the
    ``problems`` (a JSON list of lines).

    :param status_file: what `uam run` wrote before stopping the recorder ({"published":
        {topic: n}, "problems": [...]}); missing: the run did not finish.
    :param counts: messages per topic in the bag.
    :param unreadable: messages per topic skipped for want of a readable stamp.
    """
    try:
        with open(status_file) as f:
            told = json.loads(f.read())
        published = {str(t): int(n) for t, n in told['published'].items()}
        problems = [str(p) for p in told['problems']]
    except FileNotFoundError:
        published, problems = {}, ['the run did not finish']
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        published, problems = {}, [f'unreadable run status {status_file}: {exc}']
    lost = {t: (counts.get(t, 0), n) for t, n in published.items() if counts.get(t, 0) != n}
    if lost:
        problems.append(lost_line(lost))
    if unreadable:
        problems.append('messages without a readable stamp: ' + ', '.join(
            f'{t} {n}' for t, n in sorted(unreadable.items())))
    return {'complete': 'false' if problems else 'true', 'problems': json.dumps(problems)}


# A real-time run may spend this share of its ticks on the failsafe (a command late now and
# then) and this share below the real-time factor asked for, and still count as flown.
FAILSAFE_SHARE = 0.01
RTF_SHORTFALL = 0.9


def foreign_line(foreign: dict) -> str:
    """Return '/topic by node, node; ...' of foreign publishers.

    :param foreign: {topic: [node names]}.
    :return: the line.
    """
    return '; '.join(f'{topic} by {", ".join(names)}' for topic, names in foreign.items())


def run_problems(result: dict) -> list[str]:
    """What makes a finished run untrue to what was asked, one line each (empty: none).

    :param result: the run's metrics (trace_metrics).
    :return: foreign publishers that could reach the flight (isolated), a real-time run
        that spent more than FAILSAFE_SHARE of its ticks in failsafe,
        or ran below RTF_SHORTFALL of its real-time factor.
    """
    problems = []
    foreign = result.get('foreign_publishers')
    if foreign and not result.get('foreign_kept_out'):
        problems.append('foreign publishers on the graph\'s topics, whose messages the nodes '
                        'cannot tell from the graph\'s in this process mode (run composed): '
                        + foreign_line(foreign))
    target_rtf = result.get('target_real_time_factor')
    if result.get('mode') == 'graph-realtime' and target_rtf is not None:
        ticks = max(int(result.get('ticks', result.get('steps', 0))), 1)
        failsafe = int(result.get('failsafe_ticks', 0))
        if failsafe > FAILSAFE_SHARE * ticks:
            problems.append(f'{failsafe} of {ticks} ticks flew on the failsafe (commands '
                            f'missing or stale): not the controller\'s flight')
        achieved = float(result.get('real_time_factor', 0.0))
        if achieved < RTF_SHORTFALL * target_rtf:
            problems.append(f'ran at {achieved:.3g}x real time, not the {target_rtf:g}x asked')
    return problems


def format_metrics(m: dict) -> str:
    """Return a run's metrics as the lines `uam batch`, `run` and `analyze` print.

    :param m: the metrics (scenario, controller, plant, the RMSEs, the variation; the
        trajectory and the timing when present).
    :return: the lines as one string.
    """
    trajectory = f", trajectory {m['trajectory']}" if 'trajectory' in m else ''
    lines = [f"scenario {m['scenario']}, controller {m['controller']}{trajectory}, "
             f"plant {m.get('plant', '?')}",
             f"  end-effector position RMSE  {m['pos_rmse']:.6g} m   (max {m['pos_max']:.4g})",
             f"  end-effector rotation RMSE  {m['rot_rmse']:.6g} rad (max {m['rot_max']:.4g})",
             '  input total variation       ' + ', '.join(
                 f'{k} {v:.4g}' for k, v in m['variation'].items())]
    if 'wall_time' in m:
        lines.append(f"  {m['sim_time']:.3f} s simulated in {m['wall_time']:.3f} s wall: "
                     f"{m['steps_per_second']:.0f} steps/s, "
                     f"{m['real_time_factor']:.1f}x real time")
    return '\n'.join(lines)


def degraded_line(result: dict) -> str:
    """Return the one line `uam run` ends a degraded run with ('' if the run is not).

    :param result: the run's result (its ``problems``, ``bag``, ``log_dir``).
    :return: the line.
    """
    problems = result.get('problems') or []
    if not problems:
        return ''
    said = ' (the bag says so: uam_run_status)' if 'bag' in result else ''
    logs = f' (logs: {result["log_dir"]})' if result.get('log_dir') else ''
    return f'degraded: {"; ".join(problems)}{said}{logs}'


def print_result(result: dict, json_out: bool | None) -> None:
    """Print a run's result: as JSON, as text, or nothing.

    :param result: the metrics of the run.
    :param json_out: True for one JSON object, False for text, None for nothing.
    """
    if json_out is None:
        return
    if json_out:
        print(json.dumps(result), flush=True)
        return
    r = result
    lines = [format_metrics(r) + f'  ({r["mode"]}; the plant waited {r["startup_time"]:.2f} s for '
                                 f'the other nodes)']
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
    if r.get('foreign_publishers') and r.get('foreign_kept_out'):
        lines.append('  foreign publishers (kept out: the composed nodes take nothing from '
                     'DDS, the bag holds the graph\'s own messages): '
                     + foreign_line(r['foreign_publishers']))
    for problem in r.get('problems', ()):
        lines.append(f'  DEGRADED: {problem}')
    print('\n'.join(lines), flush=True)
