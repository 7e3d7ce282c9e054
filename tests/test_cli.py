"""End to end: the `uam` command line as a user runs it (batch side)."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import uam_fork
from conftest import ROOT


def uam(*args, cwd=ROOT):
    env = {**os.environ, 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    # uam_tools.entry:main is what the `uam` console script calls, here in a child of
    # tests/uam_fork.py's server (the signal-while-loading test below starts its own)
    return uam_fork.run(args, cwd=cwd, env=env, timeout=300)


def test_batch_json_has_metrics_and_timing(tmp_path):
    out = tmp_path / 'ts.csv'
    r = uam('batch', '--scenario', 'tip_mass', '--controller', 'pid', '--duration', '0.5',
            '--json', '--out', str(out))
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    for key in ('pos_rmse', 'rot_rmse', 'sim_time', 'wall_time', 'steps_per_second',
                'real_time_factor', 'variation'):
        assert key in m
    assert m['sim_time'] == 0.5 and m['steps'] == 500 and m['scenario'] == 'tip_mass'
    data = np.genfromtxt(out, delimiter=',', names=True)
    assert len(data) == 500 and data['t'][-1] == 0.499
    assert np.sqrt(np.mean(data['e_pos'] ** 2)) == m['pos_rmse'] or abs(
        np.sqrt(np.mean(data['e_pos'] ** 2)) - m['pos_rmse']) < 1e-9


def test_paper_batch_writes_table_and_figures(tmp_path):
    import matplotlib.image as mpimg
    from uam_core import params
    from uam_core.schedule import Simulation
    from conftest import CONFIG

    r = uam('paper', '--batch', '--duration', '0.3', '--no-animations', '--out', str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert 'paper' in r.stdout and 'tip_mass' in r.stdout
    runs = json.loads((tmp_path / 'metrics.json').read_text())
    assert [(m['scenario'], m['controller']) for m in runs] == [
        (s, c) for s in ('nominal', 'uav_force_x', 'tip_mass')
        for c in ('stwca', 'pid', 'implicit_stw')]
    # the metrics are those of the in-process runs of the same configs
    for m in runs:
        p = params.load(params.config_files(CONFIG, m['scenario'], m['controller']))
        ref = Simulation(p).run(0.3)
        assert m['sim_time'] == pytest.approx(0.3) and m['plant'] == 'multibody'
        for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max'):
            assert m[key] == pytest.approx(ref[key], rel=1e-12), (m['scenario'], key)
        assert m['variation'] == pytest.approx(ref['variation'], rel=1e-12)
    # the table: one row per run, ours beside the paper's (section IV's figures)
    paper = {('nominal', 'stwca'): (0.1187, 6.8767e-4), ('nominal', 'pid'): (0.1261, 0.0246),
             ('uav_force_x', 'stwca'): (0.1226, 0.0011), ('uav_force_x', 'pid'): (0.1279, 0.0256),
             ('tip_mass', 'stwca'): (0.1187, 7.1349e-4), ('tip_mass', 'pid'): (0.1519, 3.5637)}
    rows = [ln.split() for ln in (tmp_path / 'rmse_table.txt').read_text().splitlines()
            if len(ln.split()) == 6 and ln.split()[0] in ('nominal', 'uav_force_x', 'tip_mass')]
    assert len(rows) == 9  # the paper's two controllers and ours (no paper figures: nan)
    for (scen, ctrl, pos, pos_paper, rot, rot_paper), m in zip(rows, runs):
        assert (scen, ctrl) == (m['scenario'], m['controller'])
        assert float(pos) == pytest.approx(m['pos_rmse'], abs=5e-5)
        assert float(rot) == pytest.approx(m['rot_rmse'], rel=1e-3)
        want = paper.get((scen, ctrl), (float('nan'),) * 2)
        assert float(pos_paper) == pytest.approx(want[0], rel=1e-3, nan_ok=True)
        assert float(rot_paper) == pytest.approx(want[1], rel=1e-3, nan_ok=True)
    for name in ('fig5_trajectory_nominal.png', 'fig6_errors_nominal.png',
                 'fig7_inputs_nominal.png', 'fig8_errors_uav_force_x.png',
                 'fig9_errors_tip_mass.png', 'fig10_normalised_rmse.png',
                 'fig11_normalised_variation.png'):
        img = mpimg.imread(tmp_path / name)  # a PNG that decodes
        assert img.shape[0] > 200 and img.shape[1] > 200, name
        assert img[..., :3].std() > 0.01, name  # something is drawn on it
    for scen in ('nominal', 'uav_force_x', 'tip_mass'):
        for ctrl in ('stwca', 'pid'):
            data = np.genfromtxt(tmp_path / f'{scen}-{ctrl}.csv', delimiter=',', names=True)
            assert len(data) == 300 and data['t'][-1] == pytest.approx(0.299)


def test_plant_choice_and_unknown_controller(tmp_path):
    from uam_core import params
    from uam_core.schedule import Simulation
    from conftest import CONFIG

    got = {}
    for plant in ('paper', 'multibody'):
        r = uam('batch', '--plant', plant, '--duration', '0.2', '--json', '--out',
                str(tmp_path / f'{plant}.csv'))
        assert r.returncode == 0, r.stderr
        got[plant] = json.loads(r.stdout)
        assert got[plant]['plant'] == plant
        # the run is the in-process run on that plant, not a label on another
        p = params.load(params.config_files(CONFIG, 'nominal', 'stwca'))
        p['scenario.plant'] = plant
        ref = Simulation(p).run(0.2)
        assert got[plant]['pos_rmse'] == pytest.approx(ref['pos_rmse'], rel=1e-12)
        assert got[plant]['rot_rmse'] == pytest.approx(ref['rot_rmse'], rel=1e-12)
    assert got['paper']['rot_rmse'] != got['multibody']['rot_rmse']
    r = uam('batch', '--controller', 'lqr', '--duration', '0.2')
    assert r.returncode == 2 and 'no such controller "lqr"' in r.stderr
    assert r.stderr.count('\n') == 1


def test_bad_numbers_are_one_line_usage_errors(tmp_path):
    for value in ('nan', 'inf', '0', '-1'):
        r = uam('batch', '--duration', value, '--out', str(tmp_path / 'o.csv'))
        assert r.returncode == 2 and '--duration' in r.stderr, (value, r.stderr)
        assert 'Traceback' not in r.stderr and not (tmp_path / 'o.csv').exists()
    r = uam('batch', '--duration', '1e-9', '--out', str(tmp_path / 'o.csv'))
    assert r.returncode == 2 and 'shorter than one control period' in r.stderr
    assert r.stderr.count('\n') == 1
    r = uam('replay', str(tmp_path / 'x.mcap'), '--rate', 'nan')
    assert r.returncode == 2 and '--rate' in r.stderr


def test_outputs_never_replace_a_recorded_run(tmp_path):
    from uam_tools import bag
    rec = tmp_path / 'run.mcap'
    r = uam('batch', '--duration', '0.2', '--record', str(rec), '--out', str(tmp_path / 'a.csv'))
    assert r.returncode == 0, r.stderr
    before = rec.read_bytes()
    r = uam('batch', '--duration', '0.2', '--out', str(rec))
    assert r.returncode == 2 and 'refusing to overwrite it with a time series' in r.stderr
    same = tmp_path / 'same'
    r = uam('batch', '--duration', '0.2', '--out', str(same), '--record', str(same))
    assert r.returncode == 2 and 'same file' in r.stderr and not same.exists()
    r = uam('batch', '--duration', '0.2', '--record', str(tmp_path))
    assert r.returncode == 2 and 'a folder' in r.stderr
    assert rec.read_bytes() == before and bag.check(rec).readable


def _start(args, tmp_path):
    env = {**os.environ, 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    # SIGINT as a terminal's Ctrl-C delivers it (a background job would ignore it)
    return subprocess.Popen([sys.executable, '-m', 'uam_tools.entry', *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def test_signal_during_batch_keeps_the_bag_and_the_series(tmp_path):
    from uam_tools import bag
    for sig in (signal.SIGINT, signal.SIGTERM):
        rec, out = tmp_path / f'{sig.name}.mcap', tmp_path / f'{sig.name}.csv'
        p = _start(['batch', '--duration', '60', '--record', str(rec), '--out', str(out)],
                   tmp_path)
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and (not rec.exists()
                                                   or rec.stat().st_size < 300_000):
                time.sleep(0.05)  # until a few chunks are written
            p.send_signal(sig)
            _, err = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
        assert p.returncode == 130, err
        assert 'Traceback' not in err and 'interrupted at t=' in err.strip().splitlines()[-1]
        report = bag.check(rec)
        assert report.readable, report.error  # closed whole, summary and all
        rows = sum(1 for _ in open(out)) - 1
        assert rows > 100 and report.messages['/uam/odom'] == rows  # the same ticks
        # the bag says the run was stopped, as a graph bag does (uam bag check, analyze)
        status = report.metadata['uam_run_status']
        assert status['complete'] == 'false', status
        assert json.loads(status['problems']) == [
            f'the run was stopped by a signal at t={rows * 0.001:.3f} s of 60 s']
        check = uam('bag', 'check', str(rec))
        assert 'run: INCOMPLETE: the run was stopped by a signal' in check.stdout, check.stdout
    # a run that reached its end says so
    done = tmp_path / 'done.mcap'
    assert uam('batch', '--duration', '0.05', '--record', str(done),
               '--out', str(tmp_path / 'done.csv')).returncode == 0
    assert bag.check(done).metadata['uam_run_status'] == {'complete': 'true', 'problems': '[]'}


def test_signal_while_loading_is_one_line(tmp_path):
    # The signal is sent from inside the import of the command line, so it surely comes
    # while loading, whatever the machine's speed.
    code = (
        "import builtins, os, signal, sys\n"
        "real = builtins.__import__\n"
        "def hook(name, globals=None, locals=None, fromlist=(), level=0):\n"
        "    if 'cli' in (fromlist or ()) and not os.environ.get('SENT'):\n"
        "        os.environ['SENT'] = '1'\n"
        "        os.kill(os.getpid(), signal.SIGINT)\n"
        "    return real(name, globals, locals, fromlist, level)\n"
        "builtins.__import__ = hook\n"
        "from uam_tools import entry\n"
        "sys.exit(entry.main(['batch', '--duration', '60', '--out', sys.argv[1]]))\n")
    env = {**os.environ, 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    out = tmp_path / 'o.csv'
    r = subprocess.run([sys.executable, '-c', code, str(out)], capture_output=True, text=True,
                       cwd=ROOT, env=env, timeout=120,
                       preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert r.returncode == 130 and r.stderr.strip() == 'uam: interrupted', r.stderr
    assert not out.exists()  # it stopped before running


def test_replay_of_a_file_without_messages_is_an_error(tmp_path, domain):
    from uam_tools import bag
    empty = tmp_path / 'empty.mcap'
    with bag.BagWriter(empty) as w:
        w.add_topic('/uam/odom', 'nav_msgs/msg/Odometry')
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(domain), 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    r = subprocess.run([sys.executable, '-m', 'uam_tools.entry', 'replay', str(empty),
                        '--wait', '0'],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert r.returncode == 2 and 'no messages to replay' in r.stderr, r.stderr
