"""Tests of `uam sweep`: specs, the local pool, a local Dask cluster, resume, figures.

`uam sweep`: specs and their errors, the local pool, a real local Dask cluster, results
kept across Ctrl-C and --resume, diverged runs, figures.
"""

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import uam_fork

ROOT = Path(__file__).resolve().parents[1]
UAM = [sys.executable, '-m', 'uam_tools.entry']
CONFIG = ROOT / 'config'

GRID = """\
scenarios: [tip_mass]
controllers: [stwca, pid]
duration: 3.0
grid:
  scenario.tip_weight: [0.0, 1.5]
"""
RANDOM = """\
scenarios: [uav_force_x]
controllers: [stwca]
duration: 3.0
random:
  samples: 2
  seed: 11
  uniform: {helix.radius: [0.3, 0.8]}
  normal: {scenario.uav_force_start: [1.0, 0.2]}
"""
TIMING = ('wall_time', 'run_wall_time', 'steps_per_second', 'real_time_factor')


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(ROOT / 'src' / p) for p in ('uam_core', 'uam_runtime', 'uam_tools')]
        + [env.get('PYTHONPATH', '')])
    return env


def uam(*args, check=True, timeout=300):
    r = uam_fork.run(args, cwd=ROOT, env=_env(), timeout=timeout)  # a child of its server
    if check:
        assert r.returncode == 0, r.stderr
    return r


def rows(folder):
    with open(Path(folder) / 'results.csv', newline='') as f:
        return list(csv.DictReader(f))


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def _same_runs(a, b):
    """Every column but the timings equal, run by run (order of finishing aside)."""
    by_id = {r['run_id']: r for r in b}
    assert sorted(by_id) == sorted(r['run_id'] for r in a)
    for r in a:
        assert {k: v for k, v in r.items() if k not in TIMING} == \
               {k: v for k, v in by_id[r['run_id']].items() if k not in TIMING}


@pytest.fixture(scope='module')
def local(tmp_path_factory):
    """The grid and the random sweep run once on the local pool of 2 processes."""
    base = tmp_path_factory.mktemp('local')
    out = {}
    for name, text in (('grid', GRID), ('random', RANDOM)):
        spec = write(base, f'{name}.yaml', text)
        r = uam('sweep', spec, '--out', base / name, '--workers', 2)
        out[name] = (spec, base / name, r)
    return out


def test_grid_on_the_local_pool(local):
    spec, folder, r = local['grid']
    got = rows(folder)
    assert len(got) == 4 and len({g['run_id'] for g in got}) == 4
    assert {(g['controller'], float(g['scenario.tip_weight'])) for g in got} == \
           {(c, w) for c in ('stwca', 'pid') for w in (0.0, 1.5)}
    for g in got:
        assert g['status'] == 'ok' and g['reason'] == '' and g['scenario'] == 'tip_mass'
        assert float(g['sim_time']) == 3.0 and int(g['steps']) == 3000
        assert math.isfinite(float(g['pos_rmse'])) and float(g['run_wall_time']) > 0
    # more payload, more error, for both controllers
    for c in ('stwca', 'pid'):
        e = {float(g['scenario.tip_weight']): float(g['pos_rmse']) for g in got
             if g['controller'] == c}
        assert e[1.5] > e[0.0]
    assert 'local pool of 2 worker processes' in r.stderr
    figs = sorted(p.name for p in (folder / 'figures').iterdir())
    assert figs == ['pos_rmse-vs-scenario.tip_weight.png']
    assert json.loads((folder / 'sweep.json').read_text())['axes'] == [
        {'name': 'scenario.tip_weight', 'kind': 'grid'}]


def test_a_sweep_row_is_the_uam_batch_of_the_same_run(local, tmp_path):
    _, folder, _ = local['grid']
    row = next(g for g in rows(folder) if g['controller'] == 'pid'
               and g['scenario.tip_weight'] == '1.5')
    extra = write(tmp_path, 'w.yaml', '/**:\n  ros__parameters:\n    scenario:\n'
                                      '      tip_weight: 1.5\n')
    r = uam('batch', '--scenario', 'tip_mass', '--controller', 'pid', '--duration', 3,
            '--params-file', extra, '--json', '--out', tmp_path / 'b.csv')
    m = json.loads(r.stdout)
    for k in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max', 'sim_time', 'steps'):
        assert float(row[k]) == m[k], k
    for n, v in m['variation'].items():
        assert float(row[f'variation.{n}']) == v


def test_random_sweep_on_the_local_pool(local):
    spec, folder, _ = local['random']
    got = sorted(rows(folder), key=lambda g: g['run_id'])
    assert [g['sample'] for g in got] == ['0', '1']
    radius = [float(g['helix.radius']) for g in got]
    start = [float(g['scenario.uav_force_start']) for g in got]
    assert all(0.3 <= x <= 0.8 for x in radius) and radius[0] != radius[1]
    assert start[0] != start[1]
    assert all(g['status'] == 'ok' for g in got)
    assert got[0]['pos_rmse'] != got[1]['pos_rmse']
    # the same spec draws the same values
    listing = uam('sweep', spec, '--dry-run').stdout
    for x in radius:
        assert f'helix.radius={x!r}' in listing


@pytest.fixture
def dask_cluster(tmp_path):
    """Start a `dask scheduler` and two `dask worker` processes on 127.0.0.1.

    `dask scheduler` on 127.0.0.1 and two `dask worker` processes, each in a process
    group of its own, ended by that group.
    """
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    address = f'tcp://127.0.0.1:{port}'
    dask = Path(sys.executable).with_name('dask')
    env = _env()
    procs = []

    def start(*args, log):
        procs.append(subprocess.Popen([str(dask), *args], cwd=tmp_path, env=env,
                                      stdout=open(tmp_path / log, 'w'),
                                      stderr=subprocess.STDOUT, start_new_session=True))
    try:
        start('scheduler', '--host', '127.0.0.1', '--port', str(port), '--no-dashboard',
              log='scheduler.log')
        for i in range(2):
            start('worker', address, '--nthreads', '1', '--no-dashboard', '--host',
                  '127.0.0.1', '--local-directory', str(tmp_path / f'w{i}'), log=f'w{i}.log')
        from distributed import Client
        deadline = time.monotonic() + 90
        client = None
        while time.monotonic() < deadline:
            try:
                client = client or Client(address, timeout=5, set_as_default=False)
                if len(client.scheduler_info(n_workers=-1)['workers']) == 2:
                    break
            except OSError:
                pass
            time.sleep(0.5)
        else:
            pytest.fail('the Dask cluster did not come up: ' +
                        (tmp_path / 'scheduler.log').read_text()[-500:])
        client.close()
        yield address
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_the_same_sweeps_on_a_local_dask_cluster(local, dask_cluster, tmp_path):
    for name in ('grid', 'random'):
        spec, folder, _ = local[name]
        r = uam('sweep', spec, '--out', tmp_path / name, '--engine', dask_cluster, '--no-plot')
        assert f'Dask cluster {dask_cluster} (2 workers)' in r.stderr
        _same_runs(rows(folder), rows(tmp_path / name))


def test_ctrl_c_keeps_finished_rows_and_resume_runs_only_what_is_missing(tmp_path):
    spec = write(tmp_path, 's.yaml', GRID.replace('duration: 3.0', 'duration: 2.0'))
    out = tmp_path / 'out'
    # in a process group of its own, signalled as a whole as Ctrl-C on a terminal does
    # (the pool's processes get the SIGINT too)
    p = subprocess.Popen([*UAM, 'sweep', str(spec), '--out', str(out), '--workers', '2',
                          '--no-plot'], cwd=ROOT, env=_env(), stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    res = out / 'results.csv'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if res.exists() and len(res.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    deadline = time.monotonic() + 10  # the pool's processes end with the sweep
    while time.monotonic() < deadline:
        left = [ln for ln in subprocess.run(['ps', '-o', 'pid=,stat=', '-g', str(p.pid)],
                                            capture_output=True, text=True).stdout.splitlines()
                if ln.split()[1][0] != 'Z']  # a zombie is done, awaiting its reaping
        if not left:
            break
        time.sleep(0.1)
    assert left == [], f'processes of the sweep left running: {left}'
    first = rows(out)
    assert 1 <= len(first) < 4, err
    assert 'interrupted' in err and '--resume' in err
    before = res.read_text()
    r = uam('sweep', spec, '--out', out, '--resume', '--no-plot')
    assert f'{4 - len(first)} of 4 runs to do' in r.stderr
    done = rows(out)
    assert res.read_text().startswith(before)  # the finished rows untouched
    assert sorted(g['run_id'] for g in done) == [f'r{i:05d}' for i in range(4)]
    assert all(g['status'] == 'ok' for g in done)
    complete = res.read_text()
    again = uam('sweep', spec, '--out', out, '--resume', '--no-plot')
    assert '0 of 4 runs to do' in again.stderr and res.read_text() == complete


def test_a_killed_worker_fails_its_runs_and_the_sweep_goes_on(tmp_path):
    """SIGKILL to a pool worker: in-flight runs fail with the reason; --resume reruns them.

    SIGKILL to a worker of the local pool: the runs in flight are `failed` with the
    reason, the others run on a new pool, and --resume runs the failed ones again.
    """
    spec = write(tmp_path, 'k.yaml', 'controllers: [pid]\nduration: 1.0\ngrid:\n'
                                     '  helix.radius: [0.3, 0.4, 0.5, 0.6]\n')
    out = tmp_path / 'out'
    p = subprocess.Popen([*UAM, 'sweep', str(spec), '--out', str(out), '--workers', '2',
                          '--no-plot'], cwd=ROOT, env=_env(), stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the workers are the forkserver's children; the first to exist is killed
    deadline, victim = time.monotonic() + 60, None
    while victim is None and time.monotonic() < deadline and p.poll() is None:
        kids = subprocess.run(['ps', '-o', 'pid=,args=', '--ppid', str(p.pid)],
                              capture_output=True, text=True).stdout.splitlines()
        server = [k.split()[0] for k in kids if 'forkserver' in k]
        if server:
            workers = subprocess.run(['ps', '-o', 'pid=', '--ppid', server[0]],
                                     capture_output=True, text=True).stdout.split()
            victim = int(workers[0]) if workers else None
        time.sleep(0.05)
    assert victim is not None
    os.kill(victim, signal.SIGKILL)
    _, err = p.communicate(timeout=120)
    got = rows(out)
    failed = [g for g in got if g['status'] == 'failed']
    assert p.returncode == 1 and len(got) == 4, err
    assert failed and all(g['reason'] == 'its worker process died' for g in failed)
    r = uam('sweep', spec, '--out', out, '--resume', '--no-plot')
    assert f'{len(failed)} of 4 runs to do' in r.stderr
    assert sorted(g['status'] for g in rows(out)) == ['ok'] * 4
    assert sorted(g['run_id'] for g in rows(out)) == [f'r{i:05d}' for i in range(4)]


def test_a_diverging_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = write(tmp_path, 'd.yaml', 'scenarios: [nominal]\ncontrollers: [pid]\n'
                                     'duration: 3.0\ngrid:\n  scenario.tip_weight: [0.0, 90.0]\n')
    uam('sweep', spec, '--out', tmp_path / 'o', '--workers', 2)
    got = {g['scenario.tip_weight']: g for g in rows(tmp_path / 'o')}
    assert got['0.0']['status'] == 'ok' and float(got['0.0']['sim_time']) == 3.0
    bad = got['90.0']
    assert bad['status'] == 'diverged' and 'above the bound 1 m' in bad['reason']
    assert float(bad['sim_time']) < 3.0 and float(bad['pos_max']) > 1.0
    assert (tmp_path / 'o' / 'figures' / 'pos_rmse-vs-scenario.tip_weight.png').is_file()


def test_a_non_finite_state_is_diverged_not_a_crash(load, monkeypatch):
    """The plant's own check (PlantDiverged) ends the run; the row says so."""
    from uam_core import plant as plant_mod
    from uam_tools.sweep.worker import run_one
    real, calls = plant_mod.MultibodyPlant.f, []

    def f(self, x):  # the dynamics blow up after 50 steps (4 evaluations a step)
        calls.append(1)
        return real(self, x) * (math.nan if len(calls) > 200 else 1.0)
    monkeypatch.setattr(plant_mod.MultibodyPlant, 'f', f)
    # the reference step, which calls f (the compiled RK4 bookkeeping calls ABA itself)
    monkeypatch.setattr(plant_mod.kernels, 'ENABLED', False)
    out = run_one({'run_id': 'x', 'params': load(), 'duration': 1.0, 'bound': 1.0})
    assert out['status'] == 'diverged'
    assert out['reason'] == 'PlantDiverged: multibody plant state is no longer finite'
    assert out['sim_time'] == pytest.approx(0.05)  # metrics of the ticks that ran


BAD = [
    ('grid:\n  scenario.tip_wieght: [0.0]\n', 'grid.scenario.tip_wieght: unknown parameter'),
    ('grid:\n  scenario.tip_weight: [0.0, -1.0]\n',
     'grid.scenario.tip_weight: value -1.0 is out of range'),
    ('grid:\n  helix.radius: [fast]\n', "grid.helix.radius: expected a double, got 'fast'"),
    ('grid:\n  scenario.uav_force[3]: [1.0]\n',
     'grid.scenario.uav_force[3]: scenario.uav_force has no element [3]'),
    ('grid:\n  control.law: [pid]\n', 'grid.control.law: not an axis'),
    ('grid:\n  scenario.tip_weight: 1.0\n', 'grid.scenario.tip_weight: expected a non-empty list'),
    ('scenarios: [windy]\n', "scenarios: no such scenario 'windy'"),
    ('controllers: [lqr]\n', "controllers: no such controller 'lqr'"),
    ('grids:\n  helix.radius: [0.5]\n', 'grids: unknown entry'),
    ('random:\n  samples: 3\n  uniform: {helix.radius: [0.8, 0.3]}\n',
     'random.uniform.helix.radius: low 0.8 is above high 0.3'),
    ('random:\n  samples: 50\n  seed: 1\n  normal: {scenario.tip_weight: [0.0, 1.0]}\n',
     'random.normal.scenario.tip_weight: sample '),
    ('random:\n  samples: 0\n  uniform: {helix.radius: [0.3, 0.8]}\n',
     'random.samples: expected an integer >= 1, got 0'),
    ('random:\n  samples: 2\n  uniform: {scenario.plant: [0.0, 1.0]}\n',
     'random.uniform.scenario.plant: random draws need a number'),
    ('duration: -1.0\n', 'duration: -1.0 must be > 0'),
    ('repeats: 1.5\n', 'repeats: expected an integer >= 1, got 1.5'),
    ('metric: speed\n', "metric: 'speed' is not one of"),
    ('grid:\n  rates.control: [300.0]\n', 'rates.control: 300.0 Hz does not divide'),
    ('grid: [1, 2\n', 'not valid YAML'),
    ('params_files: [nowhere.yaml]\n', 'params_files: '),
    ('params_files: [w.yaml]\ngrid:\n  scenario.dryden.intensity: [[1.0, 1.0, 0.5]]\n',
     'scenario.wind.speed: must be > 0 with Dryden turbulence'),
    ('- a list\n', 'expected a mapping'),
]


@pytest.mark.parametrize('text, message', BAD)
def test_bad_specs_are_one_line_naming_file_axis_and_value(tmp_path, capsys, text, message):
    from uam_tools import cli
    spec = write(tmp_path, 'bad.yaml', text)
    write(tmp_path, 'w.yaml', '/**:\n  ros__parameters:\n    scenario:\n      wind:\n'
                              '        drag_coefficient: 0.1\n')
    rc = cli.main(['sweep', str(spec), '--out', str(tmp_path / 'o')])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count('\n') == 1 and err.startswith(f'uam sweep: error: {spec}'), err
    assert message in err, err
    assert not (tmp_path / 'o').exists()  # nothing started


def test_a_bad_or_unreachable_engine_is_one_line_and_touches_nothing(tmp_path):
    spec = write(tmp_path, 's.yaml', GRID)
    for address, message in (('nonsense://x', 'not a Dask scheduler address'),
                             ('tcp://127.0.0.1:9', 'cannot reach the Dask scheduler')):
        r = uam('sweep', spec, '--out', tmp_path / 'o', '--engine', address, '--timeout', 1,
                check=False)
        assert r.returncode == 2 and r.stderr.count('\n') == 1, r.stderr
        assert r.stderr.startswith(f'uam sweep: error: --engine {address}: {message}')
        assert not (tmp_path / 'o').exists()


def test_an_existing_results_file_needs_resume_and_the_same_spec(tmp_path, capsys):
    from uam_tools import cli
    from uam_tools.sweep.results import RESULTS, ResultsWriter, columns
    from uam_tools.sweep.spec import load_spec
    spec = write(tmp_path, 's.yaml', GRID)
    out = tmp_path / 'o'
    out.mkdir()
    sweep = load_spec(spec, CONFIG)
    w = ResultsWriter(out / RESULTS, columns(['scenario.tip_weight']))
    w.write({'sweep_id': 'feedfeedfeed', 'run_id': 'r00000', 'status': 'ok'})
    w.close()
    assert cli.main(['sweep', str(spec), '--out', str(out)]) == 2
    assert 'exists (--resume completes it' in capsys.readouterr().err
    assert cli.main(['sweep', str(spec), '--out', str(out), '--resume']) == 2
    err = capsys.readouterr().err
    assert f'holds sweep feedfeedfeed, {spec} is sweep {sweep.sweep_id}' in err
    assert cli.main(['sweep', str(spec), '--out', str(tmp_path / 'none'), '--resume']) == 2
    assert 'nothing to resume' in capsys.readouterr().err


def test_resume_drops_failed_and_torn_rows(tmp_path):
    from uam_tools.sweep.results import RESULTS, ResultsWriter, columns, prepare, read_rows
    from uam_tools.sweep.spec import load_spec
    sweep = load_spec(write(tmp_path, 's.yaml', GRID), CONFIG)
    out = tmp_path / 'o'
    out.mkdir()
    header = columns(['scenario.tip_weight'])
    w = ResultsWriter(out / RESULTS, header)
    for rid, status in (('r00000', 'ok'), ('r00001', 'failed'), ('r00002', 'diverged')):
        w.write({'sweep_id': sweep.sweep_id, 'run_id': rid, 'status': status, 'pos_rmse': 0.25})
    w.close()
    with open(out / RESULTS, 'a') as f:
        f.write(f'{sweep.sweep_id},r00003,tip_ma')  # a row cut by a power loss
    done = prepare(out, sweep, header, resume=True)
    assert done == {'r00000', 'r00002'}
    h, kept = read_rows(out / RESULTS)
    assert h == header and [r['run_id'] for r in kept] == ['r00000', 'r00002']
    assert kept[0]['pos_rmse'] == '0.25'


def test_params_files_apply_after_the_scenario(tmp_path):
    from uam_tools.sweep.spec import load_spec
    spec = CONFIG / 'sweeps' / 'gust.yaml'
    sweep = load_spec(spec, CONFIG)
    assert len(sweep.runs) == 2 * 4 * 3
    r = sweep.runs[-1]
    assert r.params['scenario.wind.speed'] == 4.0 and r.params['scenario.wind.start'] == 5.0
    assert r.params['scenario.dryden.intensity'] == (4.0, 4.0, 2.0)
    assert r.params['scenario.dryden.seed'] == 2.0


def test_repeats_seeds_and_array_elements(tmp_path):
    from uam_tools.sweep.spec import load_spec
    spec = write(tmp_path, 's.yaml', 'controllers: [stwca, pid]\nrepeats: 3\nseed: 40\n'
                 'grid:\n  scenario.uav_force[0]: {linspace: [0.0, 5.0, 3]}\n')
    sweep = load_spec(spec, CONFIG)
    assert len(sweep.runs) == 2 * 3 * 3
    assert [r.seed for r in sweep.runs[:3]] == [40, 41, 42]
    assert sorted({r.values['scenario.uav_force[0]'] for r in sweep.runs}) == [0.0, 2.5, 5.0]
    r = next(r for r in sweep.runs if r.values['scenario.uav_force[0]'] == 2.5)
    assert r.params['scenario.uav_force'] == (2.5, 0.0, 0.0)
    # each run's seed seeds the turbulence
    assert [r.params['scenario.dryden.seed'] for r in sweep.runs[:3]] == [40.0, 41.0, 42.0]
    assert load_spec(spec, CONFIG).sweep_id == sweep.sweep_id
    spec.write_text(spec.read_text().replace('seed: 40', 'seed: 41'))
    assert load_spec(spec, CONFIG).sweep_id != sweep.sweep_id


def test_plot_marks_diverged_runs_and_draws_a_heat_map_of_two_axes(tmp_path, capsys):
    from uam_tools import cli
    from uam_tools.sweep.plot import plot_sweep
    from uam_tools.sweep.results import RESULTS, ResultsWriter, columns, prepare
    from uam_tools.sweep.spec import load_spec
    spec = write(tmp_path, 's.yaml', 'controllers: [stwca, pid]\nrepeats: 2\ngrid:\n'
                 '  scenario.tip_weight: [0.0, 1.0, 2.0]\n  helix.radius: [0.3, 0.6]\n')
    sweep = load_spec(spec, CONFIG)
    out = tmp_path / 'o'
    header = columns(['scenario.tip_weight', 'helix.radius'])
    prepare(out, sweep, header, resume=False)
    w = ResultsWriter(out / RESULTS, header)
    for r in sweep.runs:
        bad = r.controller == 'pid' and r.values['scenario.tip_weight'] == 2.0
        w.write({'sweep_id': sweep.sweep_id, 'run_id': r.run_id, 'scenario': r.scenario,
                 'controller': r.controller, **r.values, 'pos_rmse': 0.01 * (1 + r.seed),
                 'status': 'diverged' if bad else 'ok'})
    w.close()
    files = plot_sweep(out)
    assert [f.name for f in files] == ['pos_rmse-vs-scenario.tip_weight.png',
                                       'pos_rmse-vs-helix.radius.png', 'pos_rmse-heatmap.png']
    assert all(f.stat().st_size > 10000 for f in files)
    assert cli.main(['sweep', 'plot', str(out), '--metric', 'nope']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--metric nope: not one of pos_rmse' in err
