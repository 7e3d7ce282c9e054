"""Tests of README promises a user relies on, through the `uam` command line.

README promises a user relies on, through the `uam` command line: compare and plot
contents, replay stopping on a signal in a long wait, exit codes, and "a ROS_DOMAIN_ID you
set is used as it is".
"""

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import uam_fork
from conftest import ROOT

ENV_PATH = f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools:{ROOT}/src/uam_runtime'


def _env(**extra):
    env = {**os.environ, 'PYTHONPATH': ENV_PATH, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env.update(extra)
    return env


def uam(*args, env=None, timeout=300):
    return uam_fork.run(args, cwd=ROOT, env=env or _env(), timeout=timeout)  # a server's child


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp('bags')
    out = {}
    for ctrl in ('stwca', 'pid'):
        rec = d / f'{ctrl}.mcap'
        r = uam('batch', '--controller', ctrl, '--duration', '0.4', '--record', str(rec),
                '--out', str(d / f'{ctrl}.csv'), '--json')
        assert r.returncode == 0, r.stderr
        out[ctrl] = (rec, json.loads(r.stdout))
    return d, out


def test_compare_shows_each_runs_metrics_side_by_side(bags):
    _, runs = bags
    a, b = runs['stwca'][0], runs['pid'][0]
    r = uam('compare', str(a), str(b), '--json')
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert [g['controller'] for g in got] == ['stwca', 'pid']
    for g, ctrl in zip(got, ('stwca', 'pid')):
        m = runs[ctrl][1]  # the batch run's own metrics
        assert g['samples'] == 400
        for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max'):
            assert g[key] == pytest.approx(m[key], rel=1e-9), (ctrl, key)
        assert g['variation'] == pytest.approx(m['variation'], rel=1e-9)
    table = uam('compare', str(a), str(b))
    assert table.returncode == 0, table.stderr
    rows = table.stdout.splitlines()
    lines = {ln.split('  ')[0].strip(): ln.split() for ln in rows if ln.strip()}
    assert 'nominal/stwca' in rows[0] and 'nominal/pid' in rows[0]
    pos = lines['pos RMSE [m]'][-2:]
    assert float(pos[0]) == pytest.approx(got[0]['pos_rmse'], rel=1e-4)
    assert float(pos[1]) == pytest.approx(got[1]['pos_rmse'], rel=1e-4)
    rot = lines['rot RMSE [rad]'][-2:]
    assert float(rot[0]) == pytest.approx(got[0]['rot_rmse'], rel=1e-4)
    r = uam('compare', str(a))
    assert r.returncode == 2 and 'required' in r.stderr  # needs two runs (argparse's usage)


def test_plot_draws_the_papers_figures_from_bags(bags, tmp_path):
    import matplotlib.image as mpimg
    _, runs = bags
    out = tmp_path / 'plots'
    r = uam('plot', str(runs['stwca'][0]), str(runs['pid'][0]), '-o', str(out))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob('*.png'))
    assert names == ['error_split.png', 'fig10_normalised_rmse.png',
                     'fig11_normalised_variation.png', 'fig5_trajectory_nominal.png',
                     'fig6_errors_nominal.png', 'fig7_inputs_nominal.png']
    for n in names:
        img = mpimg.imread(out / n)
        assert min(img.shape[:2]) > 200 and img[..., :3].std() > 0.01, n
    assert all(str(out / n) in r.stdout for n in names) or str(out) in r.stdout


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_replay_stops_on_a_signal_during_a_long_wait(bags, domain, sig):
    _, runs = bags
    env = _env(ROS_DOMAIN_ID=str(domain))
    p = subprocess.Popen([sys.executable, '-m', 'uam_tools.entry', 'replay', str(runs['pid'][0]),
                          '--wait', '300'], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        time.sleep(4.0)  # well into its wait for subscribers (nobody subscribes)
        assert p.poll() is None, p.communicate()
        sent = time.monotonic()
        p.send_signal(sig)
        _, err = p.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err
    assert took < 5.0, took  # at once, not at the end of the 300 s wait
    assert 'Traceback' not in err


def test_exit_codes_ok_bad_input_and_failed_run(tmp_path, domain):
    env = _env(ROS_DOMAIN_ID=str(domain))
    r = uam('batch', '--duration', '0.1', '--out', str(tmp_path / 'ok.csv'))
    assert r.returncode == 0, r.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    uav:\n      mass: -2.0\n')
    r = uam('batch', '--duration', '0.1', '--params-file', str(bad), '--json', env=env)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'uav.mass' in lines[0] and '-2.0' in lines[0], r.stderr
    assert str(bad) in lines[0]
    # `uam run` checks the files before any node starts: batch's very line, exit 2
    # (uam_tools.run_commands.check_run_files)
    r = uam('run', '--duration', '0.1', '--params-file', str(bad), '--no-record', env=env)
    run_lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and run_lines == lines, r.stderr
    # the node that reads the value refuses it too, when started without that check: one
    # line naming the node, the key, the value and the file
    from uam_tools import graph
    with pytest.raises(graph.GraphError) as err:
        graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=0.1, extra_params=[bad],
                        progress=False, domain_id=domain, log_dir=tmp_path / 'logs',
                        timeout=120, json_out=None)
    assert err.value.node == 'sim_node'
    assert all(w in str(err.value) for w in ('uav.mass', '-2.0', str(bad))), str(err.value)
    # a node that dies during the run: exit 1, naming it
    p = subprocess.Popen([sys.executable, '-m', 'uam_tools.entry', 'run', '--duration', '60',
                          '--no-record', '--no-progress', '--isolated'], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        victim = None
        while victim is None and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.5)
            victim = next((pid for pid in _descendants(p.pid)
                           if b'quad_controller' in _cmdline(pid)), None)
        assert victim is not None, 'quad_controller never started'
        time.sleep(2.0)
        os.kill(victim, signal.SIGKILL)  # our own child's child, by its pid
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 1, err
    last = err.strip().splitlines()[-1]
    assert 'quad_controller' in last and 'Traceback' not in err, err


def _cmdline(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            return f.read()
    except OSError:
        return b''


def _descendants(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f'/proc/{p}/task/{p}/children') as f:
                kids = [int(c) for c in f.read().split()]
        except OSError:
            kids = []
        out += kids
        todo += kids
    return out


def test_a_ros_domain_id_you_set_is_used_as_it_is(domain):
    """`uam run` runs in the ROS_DOMAIN_ID set; unset, uam says which one it took.

    `uam run` with ROS_DOMAIN_ID set runs in that domain: a plain node there hears its
    /clock and odometry; unset, uam says which one it took.
    """
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('uam_domain_listener', context=ctx)
    heard = {'clock': [], 'odom': []}
    node.create_subscription(Clock, '/clock', lambda m: heard['clock'].append(m), 10)
    node.create_subscription(Odometry, '/uam/odom', lambda m: heard['odom'].append(m), 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    box = {}

    def run():
        # (real time, 3 s: the run's wall time must not depend on the machine's speed.
        # A lockstep run flies 10 s in about 2 s of wall time composed, and on a loaded CI
        # it ended before the listener had discovered its publishers: 0 clocks heard.)
        box['r'] = uam('run', '--realtime', '--duration', '3.0', '--no-record',
                       '--no-progress', '--json', env=_env(ROS_DOMAIN_ID=str(domain)))
    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            ex.spin_once(timeout_sec=0.05)
        worker.join()
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    r = box['r']
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])['domain_id'] == domain
    assert len(heard['clock']) > 100 and len(heard['odom']) > 100
    t = heard['clock'][-1].clock
    assert t.sec * 1e9 + t.nanosec <= 3e9
    assert math.isfinite(heard['odom'][-1].pose.pose.position.z)
    # unset: a fresh id of its own, never the default 0 every stray ROS process uses
    env = _env()
    env.pop('ROS_DOMAIN_ID', None)
    r = uam('run', '--duration', '0.2', '--no-record', '--no-progress', '--json', env=env)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert 1 <= result['domain_id'] <= 232
    np.testing.assert_allclose(result['sim_time'], 0.2)


def test_compare_tells_runs_of_one_config_apart_by_their_files(bags, tmp_path):
    _, runs = bags
    a = runs['stwca'][0]
    b = tmp_path / 'tuned.mcap'
    b.write_bytes(a.read_bytes())  # (another run of nominal/stwca)
    r = uam('compare', str(a), str(b), str(runs['pid'][0]))
    assert r.returncode == 0, r.stderr
    head = r.stdout.splitlines()[0]
    assert f'nominal/stwca ({a.name})' in head and 'nominal/stwca (tuned.mcap)' in head
    assert 'nominal/pid' in head and 'nominal/pid (' not in head  # alone: as before


def test_compare_marks_a_damaged_run(bags, tmp_path):
    """A bag that lost a chunk is marked in the table, its neighbour not.

    A bag that lost a chunk is marked in the table (and carries its warnings in --json),
    its neighbour not.
    """
    _, runs = bags
    good, src = runs['stwca'][0], runs['pid'][0]
    data = bytearray(src.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a chunk: its CRC fails
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bytes(data))
    r = uam('compare', str(good), str(cut))
    assert r.returncode == 0, r.stderr
    head = r.stdout.splitlines()[0]
    assert 'nominal/pid (!)' in head and 'nominal/stwca (!)' not in head
    assert '(!) damaged bag or incomplete run' in r.stdout and str(cut) in r.stderr
    j = json.loads(uam('compare', str(good), str(cut), '--json').stdout)
    assert 'warnings' not in j[0] and j[1]['warnings']
