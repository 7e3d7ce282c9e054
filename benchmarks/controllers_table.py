"""Issue 11: the three controllers on the three trajectories and the three scenarios.

Batch mode (in-process; the node graph flies the same numbers: tests/test_composed.py,
tests/test_trajectories.py), 1 kHz physics and control, the repository's config files
(config/trajectories/<name>.yaml for the trajectory). Prints one Markdown table: for each
trajectory and scenario, each controller's end-effector position and rotation RMSE and the
total variation of each input (U1..U4, tau1, tau2), then implicit_stw's checks against
issue 11's targets: position below PID's, rotation at or below STWCA's, every input's
variation at most twice PID's. Usage:

    .venv/bin/python benchmarks/controllers_table.py [--duration 30] [--jobs 2] [--json FILE]
        [--trajectories helix,...] [--set KEY=VALUE ...]

``--set KEY=VALUE`` (repeatable) overrides a parameter of implicit_stw's runs only (a
candidate setting; the paper's two controllers keep their files), checked by the schema
like a file's value. ``--split TRAJECTORY SCENARIO`` prints instead, for implicit_stw and
PID, the total variation of each term of the joint torques (eq. 34) and of U3 (eq. 32)
on that case (docs/implicit-stw.md, "Where the joint torques' variation comes from").
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'uam_core'))

TRAJECTORIES = ('helix', 'lemniscate', 'pick_and_place')
SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')
CONTROLLERS = ('stwca', 'pid', 'implicit_stw')
INPUTS = ('U1', 'U2', 'U3', 'U4', 'tau1', 'tau2')


def load_params(traj: str, scen: str, ctrl: str, overrides: dict | None = None) -> dict:
    """Return the checked parameters of one case; ``overrides`` {key: value} read last.

    :param traj: the trajectory; ``scen`` the scenario; ``ctrl`` the controller.
    :param overrides: values that replace the files' (implicit_stw candidates).
    :raises uam_core.params.ParamError: for a bad file, key or value (one line).
    """
    from uam_core import params
    files = params.config_files(ROOT / 'config', scen, ctrl, traj)
    if not overrides:
        return params.load(files)
    with tempfile.TemporaryDirectory() as tmp:
        extra = Path(tmp) / 'set.yaml'
        extra.write_text(yaml.safe_dump({'/**': {'ros__parameters': dict(overrides)}}))
        try:
            return params.load([*files, extra])
        except params.ParamError as exc:  # name the option, not the temporary file
            raise params.ParamError(str(exc).replace(str(extra), '--set')) from None


def run_one(job) -> tuple:
    """One batch run: (trajectory, scenario, controller, duration [s], overrides) -> metrics."""
    from uam_core.schedule import Simulation
    traj, scen, ctrl, duration, overrides = job
    p = load_params(traj, scen, ctrl, overrides if ctrl == 'implicit_stw' else None)
    return job[:3], Simulation(p).run(duration)


def table(results: dict, trajectories=TRAJECTORIES) -> str:
    """The Markdown table of ``results`` {(trajectory, scenario, controller): metrics}."""
    head = ('| trajectory | scenario | controller | pos RMSE [m] | rot RMSE [rad] | '
            + ' | '.join(f'{n} var.' for n in INPUTS) + ' | targets (implicit_stw) |')
    rows = [head, '|' + '---|' * (6 + len(INPUTS))]
    for traj in trajectories:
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


# ---------------------------------------------------------------------------------------
# --split: the terms of the joint torques and of U3, recorded at every tick

class _LoopRecorder:
    """Stands in for one InnerLoop: records its output's terms, returns the same output.

    Rows (feed-forward a_ref, damping -lambda e_dot, feedback): the three add up to the
    loop's commanded acceleration (the feedback is u_STW, or -PID).
    """

    def __init__(self, loop):
        from uam_core.control.gains import STW_LAWS
        self.loop, self.stw_law = loop, loop.law in STW_LAWS
        self.rows = []

    def __getattr__(self, name):
        return getattr(self.loop, name)

    def __call__(self, e: float, e_dot: float, a_ref: float) -> float:
        out = self.loop(e, e_dot, a_ref)
        ff = a_ref if self.stw_law or self.loop.feedforward else 0.0
        damp = -self.loop.stw.gains.lam * e_dot if self.stw_law else 0.0
        self.rows.append((ff, damp, out - ff - damp))
        return out


def split_run(traj: str, scen: str, ctrl: str, duration: float,
              overrides: dict | None = None, series: bool = False) -> dict:
    """Run one case and return the total variation of each term of tau1, tau2 and U3.

    tau = b(q, q_dot; phi, theta) + M(q) nu with nu = q_ddot_r + damping + feedback
    (eqs. 34, 36; b: gravity as the tilted arm feels it and the Coriolis terms), and
    q_ddot_r split by eq. 21's two parts: J^+ T (kappa_d_dot + K e) (the trajectory) and
    -J^+ J_beta [theta_dot phi_dot] (the UAV's measured rates), each through the CLIK's
    filtered derivative. U3 = Iyy (theta_d_ddot + damping + feedback) - gyroscopic
    term (eq. 32). Each term's variation is its own; the terms' variations need not add
    up to the whole's, so ``without`` gives the whole's variation with that term removed.

    :param traj: the trajectory; ``scen`` the scenario; ``ctrl`` the controller.
    :param duration: the simulated time [s].
    :param overrides: parameter values read last (implicit_stw candidates).
    :param series: also return every term at every tick (``'series'``).
    :return: {'metrics': the run's metrics, 'terms': {name: (tau1, tau2) variation},
        'without': {name: (tau1, tau2)}, 'u3': {name: variation}, 'attitude': {phi,
        theta: variation [rad]}}.
    """
    import pinocchio as pin
    from uam_core.control.filters import FilteredDerivative
    from uam_core.metrics import total_variation
    from uam_core.schedule import Simulation
    sim = Simulation(load_params(traj, scen, ctrl, overrides))
    clik, quad, arm = sim.clik, sim.quad, sim.arm
    arm.loops = [_LoopRecorder(loop) for loop in arm.loops]
    pitch = quad.inner['pitch'] = _LoopRecorder(quad.inner['pitch'])
    tau_acc = sim.p['clik.acceleration_filter']
    d_traj, d_rates = (FilteredDerivative(tau_acc, sim.tc) for _ in range(2))
    data = arm.model.pin.createData()
    rec = {k: [] for k in ('tau', 'bias', 'M', 'qdd_traj', 'qdd_rates', 'U3', 'gyro',
                           'phi', 'theta')}
    clik_step, quad_step, arm_step = clik.step, quad.step, arm.step

    def on_clik(meas):
        ref = clik_step(meas)
        phi, theta, _ = meas.euler
        zr = ref.zeta
        q8 = np.array((zr[0], zr[1], zr[2], zr[3], theta, phi, zr[4], zr[5]))
        _, kappa_d_dot = clik.trajectory.sample(meas.t)
        # eq. 21 without the rates term; the rest of zeta_r_dot is the rates term
        _, traj_part = clik._rate(q8, ref.kappa_d, kappa_d_dot, clik.K, clik.mu2, np.zeros(2))
        rec['qdd_traj'].append(d_traj(traj_part)[4:6])
        rec['qdd_rates'].append(d_rates(ref.zeta_dot - traj_part)[4:6])
        return ref

    def on_quad(meas, ref):
        u = quad_step(meas, ref)
        dphi, dtheta, dpsi = meas.euler_rate
        rec['U3'].append(u[2])
        rec['gyro'].append(-(quad.Izz - quad.Ixx) * dphi * dpsi if quad.model_based else 0.0)
        rec['phi'].append(meas.euler[0])
        rec['theta'].append(meas.euler[1])
        return u

    def on_arm(meas, ref):
        tau = arm_step(meas, ref)
        # the configuration arm.step gave RNEA: the base held still at the measured attitude
        rec['bias'].append(pin.rnea(arm.model.pin, data, arm._q, arm._v,
                                    np.zeros_like(arm._v))[6:8].copy())
        m = pin.crba(arm.model.pin, data, arm._q)[6:8, 6:8]
        rec['M'].append(np.triu(m) + np.triu(m, 1).T)
        rec['tau'].append(tau)
        return tau

    clik.step, quad.step, arm.step = on_clik, on_quad, on_arm
    metrics = sim.run(duration)
    a = {k: np.array(v) for k, v in rec.items()}
    loops = np.array([lp.rows for lp in arm.loops])  # (2, n, 3)
    nu = {'q_ddot_r': loops[:, :, 0].T, 'damping': loops[:, :, 1].T,
          'feedback': loops[:, :, 2].T}
    M = a['M']
    terms = {'bias (gravity, Coriolis)': a['bias']}
    terms.update({f'M {name}': np.einsum('nij,nj->ni', M, x) for name, x in nu.items()})
    terms['M q_ddot_r (trajectory part)'] = np.einsum('nij,nj->ni', M, a['qdd_traj'])
    terms['M q_ddot_r (rates part)'] = np.einsum('nij,nj->ni', M, a['qdd_rates'])
    whole = a['bias'] + sum(terms[f'M {name}'] for name in nu)
    if not np.allclose(whole, a['tau'], rtol=1e-9, atol=1e-9):
        raise RuntimeError('split: the terms do not add up to the joint torques')
    if not np.allclose(a['qdd_traj'] + a['qdd_rates'], nu['q_ddot_r'], rtol=1e-6, atol=1e-6):
        raise RuntimeError("split: eq. 21's two parts do not add up to q_ddot_r")
    p_rows = np.array(pitch.rows)
    iyy = quad.Iyy
    u3 = {'theta_d_ddot': iyy * p_rows[:, 0], 'damping': iyy * p_rows[:, 1],
          'feedback': iyy * p_rows[:, 2], 'gyroscopic': a['gyro']}
    if not np.allclose(sum(u3.values()), a['U3'], rtol=1e-9, atol=1e-9):
        raise RuntimeError('split: the terms do not add up to U3')
    tv = total_variation
    out = {'series': {'tau': a['tau'], **terms, **{f'U3 {k}': x for k, x in u3.items()},
                      'phi': a['phi'], 'theta': a['theta']}} if series else {}
    return {**out, 'metrics': metrics,
            'terms': {k: tv(x).tolist() for k, x in terms.items()},
            'without': {k: tv(a['tau'] - x).tolist() for k, x in terms.items()},
            'u3': {'U3': float(tv(a['U3'][:, None])[0]),
                   **{k: float(tv(x[:, None])[0]) for k, x in u3.items()}},
            'attitude': {'phi': float(tv(a['phi'][:, None])[0]),
                         'theta': float(tv(a['theta'][:, None])[0])}}


def split_table(traj: str, scen: str, duration: float, overrides: dict, jobs: int) -> str:
    """Return --split's Markdown table for implicit_stw and PID on one case."""
    laws = ('implicit_stw', 'pid')
    args = [(traj, scen, c, duration, overrides if c == 'implicit_stw' else None)
            for c in laws]
    with ProcessPoolExecutor(max(1, min(jobs, 2))) as ex:
        res = dict(zip(laws, ex.map(split_run, *zip(*args))))
    rows = ['| term | implicit_stw tau1 / tau2 | without it | PID tau1 / tau2 | without it |',
            '|---|---|---|---|---|']
    var = {c: res[c]['metrics']['variation'] for c in laws}
    rows.append('| whole (tau) | ' + ' | '.join(
        f"{var[c]['tau1']:.3g} / {var[c]['tau2']:.3g} | " for c in laws) + ' |')
    for name in res['pid']['terms']:
        cells = ('{:.3g} / {:.3g} | {:.3g} / {:.3g}'.format(
            *res[c]['terms'][name], *res[c]['without'][name]) for c in laws)
        rows.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    rows += ['', '| U3 term | implicit_stw | PID |', '|---|---|---|']
    rows += [f"| {k} | {res['implicit_stw']['u3'][k]:.3g} | {res['pid']['u3'][k]:.3g} |"
             for k in res['pid']['u3']]
    rows += [f"| attitude {k} [rad] | {res['implicit_stw']['attitude'][k]:.3g} | "
             f"{res['pid']['attitude'][k]:.3g} |" for k in ('phi', 'theta')]
    m = {c: res[c]['metrics'] for c in laws}
    rows += ['', 'pos RMSE [m] implicit_stw / PID: '
             f"{m['implicit_stw']['pos_rmse']:.4f} / {m['pid']['pos_rmse']:.4f}; "
             f"rot RMSE [rad]: {m['implicit_stw']['rot_rmse']:.3g} / "
             f"{m['pid']['rot_rmse']:.3g}"]
    return '\n'.join(rows)


def _setting(text: str) -> tuple[str, object]:
    """KEY=VALUE of --set, VALUE read as YAML (a number, a list, a word)."""
    key, sep, value = text.partition('=')
    if not sep or not key:
        raise argparse.ArgumentTypeError(f'--set {text!r}: not KEY=VALUE')
    try:
        return key, yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f'--set {text!r}: {str(exc).splitlines()[0]}')


def main(argv=None) -> int:
    """Run the cases and print the table (``--json FILE``: every figure too)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=30.0, help='simulated seconds per run')
    ap.add_argument('--jobs', type=int, default=2, help='runs side by side')
    ap.add_argument('--json', help='also write every run\'s metrics to this file')
    ap.add_argument('--trajectories', default=','.join(TRAJECTORIES),
                    help='comma-separated subset of ' + ', '.join(TRAJECTORIES))
    ap.add_argument('--set', type=_setting, action='append', default=[], metavar='KEY=VALUE',
                    help="override a parameter of implicit_stw's runs (repeatable)")
    ap.add_argument('--split', nargs=2, metavar=('TRAJECTORY', 'SCENARIO'),
                    help='print the terms of the joint torques and U3 of one case instead')
    args = ap.parse_args(argv)
    from uam_core.params import ParamError
    overrides = dict(args.set)
    trajectories = tuple(args.trajectories.split(','))
    bad = [t for t in trajectories if t not in TRAJECTORIES]
    if bad or (args.split and (args.split[0] not in TRAJECTORIES
                               or args.split[1] not in SCENARIOS)):
        ap.error(f"unknown trajectory or scenario {', '.join(bad) or ' '.join(args.split)} "
                 f"(trajectories: {', '.join(TRAJECTORIES)}; scenarios: {', '.join(SCENARIOS)})")
    try:
        load_params(trajectories[0], SCENARIOS[0], 'implicit_stw', overrides)
    except ParamError as exc:
        ap.error(str(exc))
    setting = ' '.join(f'{k}={v}' for k, v in overrides.items())
    if args.split:
        print(f'{args.duration:g} s batch run of {" ".join(args.split)}, 1 kHz'
              + (f'; implicit_stw with {setting}' if setting else '') + '\n')
        print(split_table(*args.split, args.duration, overrides, args.jobs))
        return 0
    jobs = [(t, s, c, args.duration, overrides) for t in trajectories for s in SCENARIOS
            for c in CONTROLLERS]
    with ProcessPoolExecutor(max(1, args.jobs)) as ex:
        results = dict(ex.map(run_one, jobs))
    print(f'{args.duration:g} s batch runs, 1 kHz physics and control'
          + (f'; implicit_stw with {setting}' if setting else '') + '\n')
    print(table(results, trajectories))
    if args.json:
        Path(args.json).write_text(json.dumps(
            [{'trajectory': t, 'scenario': s, 'controller': c, **m}
             for (t, s, c), m in results.items()], indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
