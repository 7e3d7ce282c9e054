"""Integration tests of the node graph: real node processes, real DDS, no mocks (issue 3).

Every run gets a ROS_DOMAIN_ID of its own (uam_tools.graph.allocate_domain_id: a lock file
per id, so concurrent runs on this machine never share one) and localhost-only discovery;
every test stops the processes it started (run_graph does, in a finally).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools import graph  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'


def _params(*extra):
    return params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', 'stwca')) + list(extra))


def _batch(p, duration, before_tick=None):
    sim = Simulation(p)
    ticks = int(round(duration / sim.tc))
    for k in range(ticks):
        if before_tick is not None:
            before_tick(sim, k)
        sim.tick()
    return sim


def _rclpy_context(domain_id):
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    return ctx


# ---------------------------------------------------------------------------------------
# Determinism: graph == batch, and two graph runs are identical

@pytest.fixture(scope='module')
def graph_5s(tmp_path_factory):
    """One lockstep graph run of 5 s of the nominal helix (STWCA, default rates)."""
    d = tmp_path_factory.mktemp('graph5')
    with graph.allocate_domain_id() as lease:
        r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=5.0, progress=False,
                            trace_file=d / 'trace.npz', domain_id=lease.domain_id,
                            log_dir=d / 'logs', json_out=None)
    return r, graph.load_trace(d / 'trace.npz'), graph.load_trace(d / 'trace_clik.npz')


def test_graph_equals_batch_5s(graph_5s):
    r, tr, clik = graph_5s
    p = _params()
    sim = _batch(p, 5.0)
    a = sim.trace.arrays()
    assert tr['q'].shape == a['q'].shape == (5000, 8)
    dq = np.abs(tr['q'] - a['q']).max()
    dv = np.abs(tr['v'] - a['v']).max()
    print(f'graph vs batch over 5 s: max |dq| = {dq:.3e}, max |dv| = {dv:.3e}')
    assert dq <= 1e-9 and dv <= 1e-9
    assert np.abs(tr['wrench'] - a['wrench']).max() <= 1e-9
    assert np.abs(tr['effort'] - a['effort']).max() <= 1e-9
    assert np.abs(clik['kappa_d'] - a['kappa_d']).max() <= 1e-12
    res = sim.result(1.0)
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max'):
        assert r[key] == pytest.approx(res[key], rel=1e-9, abs=1e-15), key
    for name, value in res['variation'].items():
        assert r['variation'][name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
    for key in ('pos_rmse', 'rot_rmse', 'sim_time', 'wall_time', 'steps', 'steps_per_second',
                'real_time_factor', 'scenario', 'controller', 'plant', 'variation'):
        assert key in r
    assert r['steps'] == 5000 and r['sim_time'] == pytest.approx(5.0)
    assert r['rejected_commands'] == {'wrench': 0, 'effort': 0}
    assert 'skipped_inputs' not in r  # lockstep: every node computed every tick


def test_two_lockstep_runs_identical_cli(graph_5s, tmp_path, domain):
    """A second `uam run --json` gives the same trajectory, bit for bit.

    `uam run --json` (python -m uam_tools.run_commands) again: the same trajectory, bit for
    bit.
    """
    _, first, _ = graph_5s
    trace = tmp_path / 'again.npz'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    csv = tmp_path / 'run.csv'
    out = subprocess.run([sys.executable, '-m', 'uam_tools.run_commands', '--duration', '1.0',
                          '--json', '--trace', str(trace), '--no-progress', '--out', str(csv)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    import json

    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result['sim_time'] == pytest.approx(1.0) and result['mode'] == 'graph-lockstep'
    assert result['time_series'] == str(csv) and csv.is_file()
    header = csv.read_text().splitlines()[0].split(',')
    rows = np.loadtxt(csv, delimiter=',', skiprows=1)
    assert rows.shape == (1000, len(header))
    assert np.isfinite(rows).all()  # every column, the gains of both controllers included
    # the series is the run's: t, the adapted gains of every STWCA loop and the applied
    # wrench equal those of the batch run of the same config (written with 10 digits)
    a = _batch(_params(), 1.0).trace.arrays()
    np.testing.assert_allclose(rows[:, header.index('t')], a['t'], rtol=1e-9, atol=1e-12)
    gains = [c for c in header if c.startswith(('K1_', 'K2_'))]
    assert len(gains) == 12 and gains[:2] == ['K1_z', 'K2_z']
    np.testing.assert_allclose(rows[:, [header.index(c) for c in gains]], a['gains'], rtol=1e-9)
    k1_z = rows[:, header.index('K1_z')]
    assert k1_z.max() - k1_z.min() > 0.05  # it adapted (grew, then decayed in the band)
    again = graph.load_trace(trace)
    n = len(again['q'])
    assert n == 1000
    # Lockstep is deterministic: the 1 s run is exactly the first second of the 5 s run.
    for key in ('q', 'v', 'q_true', 'v_true', 'wrench', 'effort', 'rotor_speeds'):
        assert np.array_equal(again[key], first[key][:n]), key


# ---------------------------------------------------------------------------------------
# Parameters: a bad YAML value stops a node at start-up with one line

BAD = {
    'sim_node': ('gravity', '-9.81'),
    'clik_node': ('clik.damping', '.nan'),
    'quad_controller': ('control.stwca.z.lambda', '0.0'),
    'arm_controller': ('control.stwca.q1.alpha', '510'),  # an integer for a double
}


def test_bad_yaml_value_rejected_by_each_node(tmp_path, domain):
    env = graph.node_environment(domain)
    procs = {}
    for node, (key, text) in BAD.items():
        head, _, leaf = key.rpartition('.')
        yaml_text = '/**:\n  ros__parameters:\n'
        indent = '    '
        for part in head.split('.') if head else []:
            yaml_text += f'{indent}{part}:\n'
            indent += '  '
        yaml_text += f'{indent}{leaf}: {text}\n'
        bad = tmp_path / f'bad_{node}.yaml'
        bad.write_text(yaml_text)
        argv = [str(graph.executable(node)), '--ros-args']
        for f in params_mod.config_files(CONFIG, 'nominal', 'stwca') + [bad]:
            argv += ['--params-file', str(f)]
        procs[node] = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True,
                                       start_new_session=True)
    try:
        for node, proc in procs.items():
            _, err = proc.communicate(timeout=60)
            key, text = BAD[node]
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert proc.returncode == 2, (node, err)
            assert len(lines) == 1, (node, err)  # one line, no traceback
            line = lines[0]
            assert line.startswith(f'{node}:') and key in line, line
            value = {'.nan': 'nan', '0.0': '0.0', '-9.81': '-9.81', '510': '510'}[text]
            assert value in line, line
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def test_bad_yaml_value_fails_the_run_naming_the_node(tmp_path, domain):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    helix:\n      period: -10.0\n')
    with pytest.raises(graph.GraphError) as info:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=1.0, extra_params=[bad],
                        progress=False, domain_id=domain, log_dir=tmp_path / 'logs',
                        timeout=60, json_out=None)
    msg = str(info.value)
    assert info.value.node == 'clik_node'  # the only node that reads the helix
    assert 'clik_node' in msg and 'helix.period' in msg and '-10.0' in msg
    assert f'(from {bad})' in msg  # and the file it came from
    assert '\n' not in msg


@pytest.mark.parametrize('content,words', [
    (bytes(range(128, 256)), 'not UTF-8 text'),
    (b'/**:\n  ros__parameters:\n    gravity: 9.81\n    gravity: 9.0\n', 'duplicate key'),
    (b'sim_nod:\n  ros__parameters:\n    gravity: 9.81\n', 'sim_nod: unknown node')])
def test_a_bad_file_stops_uam_run_before_any_node_starts(tmp_path, domain, content, words):
    bad = tmp_path / 'bad.yaml'
    bad.write_bytes(content)
    logs = tmp_path / 'logs'
    with pytest.raises(graph.GraphError) as info:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=1.0, extra_params=[bad],
                        progress=False, domain_id=domain, log_dir=logs, json_out=None)
    assert info.value.code == 2 and str(bad) in str(info.value) and words in str(info.value)
    assert not list(logs.glob('*.log'))  # no node was started


# ---------------------------------------------------------------------------------------
# A live run with a test node on the bus: parameter service, documented topics

TOPICS = {
    '/clock': ('rosgraph_msgs.msg', 'Clock'),
    '/uam/odom': ('nav_msgs.msg', 'Odometry'),
    '/uam/joint_states': ('sensor_msgs.msg', 'JointState'),
    '/uam/ee_pose': ('geometry_msgs.msg', 'PoseStamped'),
    '/uam/ee_desired': ('geometry_msgs.msg', 'PoseStamped'),
    '/uam/reference/base': ('trajectory_msgs.msg', 'MultiDOFJointTrajectory'),
    '/uam/reference/arm': ('trajectory_msgs.msg', 'JointTrajectory'),
    '/uam/cmd/wrench': ('geometry_msgs.msg', 'WrenchStamped'),
    '/uam/cmd/arm_effort': ('sensor_msgs.msg', 'JointState'),
    '/uam/rotor_speeds': ('sensor_msgs.msg', 'JointState'),
    '/uam/disturbance': ('geometry_msgs.msg', 'WrenchStamped'),
    '/uam/diagnostics': ('diagnostic_msgs.msg', 'DiagnosticArray'),
}
NEW_LAMBDA = 14.0
# s: long enough for the ten service calls made while it runs (each a new client,
# discovered afresh). Composed, a 3 s run was over in about a second, and the fresh-clone
# CI of 2026-12-25 03:24 saw a 12 s run (3-4 s of wall time) end before /quad_controller
# answered set_parameters.
LIVE_DURATION = 40.0


@pytest.fixture(scope='module')
def live_run(tmp_path_factory):
    """Run 12 s in lockstep while a plain rclpy node listens and sends parameter requests.

    A 12 s lockstep run; meanwhile a plain rclpy node (default QoS, standard types)
    listens to every documented topic and sends parameter set requests.
    """
    import importlib

    import rclpy
    from rcl_interfaces.msg import Parameter as ParamMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
    from rclpy.executors import SingleThreadedExecutor

    d = tmp_path_factory.mktemp('live')
    lease = graph.allocate_domain_id()
    ctx = _rclpy_context(lease.domain_id)
    node = rclpy.create_node('uam_test_listener', context=ctx)
    got: dict[str, list] = {t: [] for t in TOPICS}
    for topic, (mod, name) in TOPICS.items():
        cls = getattr(importlib.import_module(mod), name)
        node.create_subscription(cls, topic, lambda m, t=topic: got[t].append(m), 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    out: dict = {'set': {}, 'get': {}}
    box: dict = {}

    def run():
        try:
            box['result'] = graph.run_graph(
                CONFIG, 'nominal', 'stwca', duration=LIVE_DURATION, progress=False,
                trace_file=d / 'trace.npz', domain_id=lease.domain_id, log_dir=d / 'logs',
                timeout=120, json_out=None, record=d / 'live.mcap',
                node_params={'quad_controller': {'diagnostics_period': 0.0}})
        except Exception as exc:  # noqa: BLE001 - reported by the tests
            box['error'] = exc

    def call(srv, cls, req, timeout=20.0):
        cli = node.create_client(cls, srv)
        try:
            deadline = time.monotonic() + timeout
            while not cli.service_is_ready():
                assert time.monotonic() < deadline, f'no service {srv}'
                ex.spin_once(timeout_sec=0.05)
            fut = cli.call_async(req)
            while not fut.done():
                assert time.monotonic() < deadline, f'no answer from {srv}'
                ex.spin_once(timeout_sec=0.05)
            return fut.result()
        finally:
            node.destroy_client(cli)

    def dbl(name, v):
        return ParamMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                        double_value=v))

    def get(name):
        res = call('/quad_controller/get_parameters', GetParameters,
                   GetParameters.Request(names=[name]))
        return res.values[0].double_value

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    try:
        # wait until the run is ticking (the controllers' clock moves)
        deadline = time.monotonic() + 60
        while len(got['/clock']) < 50 and worker.is_alive():
            assert time.monotonic() < deadline, 'the graph did not start'
            ex.spin_once(timeout_sec=0.05)
        key = 'control.stwca.z.lambda'
        before = get(key)
        out['describe'] = call('/quad_controller/describe_parameters', DescribeParameters,
                               DescribeParameters.Request(
                                   names=[key, 'rates.control', 'uav.inertia'])).descriptors
        for label, value in (('negative', -5.0), ('zero', 0.0), ('nan', math.nan)):
            res = call('/quad_controller/set_parameters', SetParameters,
                       SetParameters.Request(parameters=[dbl(key, value)]))
            out['set'][label] = res.results[0]
            out['get'][label] = get(key)
        res = call('/quad_controller/set_parameters', SetParameters,
                   SetParameters.Request(parameters=[dbl('rates.control', 500.0)]))
        out['set']['read_only'] = res.results[0]
        out['before'] = before
        res = call('/quad_controller/set_parameters', SetParameters,
                   SetParameters.Request(parameters=[dbl(key, NEW_LAMBDA)]))
        out['set']['good'] = res.results[0]
        out['get']['good'] = get(key)
        while worker.is_alive():
            ex.spin_once(timeout_sec=0.05)
        worker.join()
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        lease.close()
    out['got'] = got
    out['bag'] = d / 'live.mcap'
    out.update(box)
    out['trace'] = graph.load_trace(d / 'trace.npz') if (d / 'trace.npz').exists() else None
    clik = d / 'trace_clik.npz'
    out['clik_trace'] = graph.load_trace(clik) if clik.exists() else None
    return out


def test_runtime_set_rejects_bad_values(live_run):
    assert 'error' not in live_run, live_run.get('error')
    for label in ('negative', 'zero', 'nan'):
        res = live_run['set'][label]
        assert not res.successful, label
        assert res.reason, label
        assert live_run['get'][label] == live_run['before'] == 10.0  # nothing changed
    assert 'must be > 0' in live_run['set']['zero'].reason
    ro = live_run['set']['read_only']
    assert not ro.successful and 'read-only' in ro.reason


def test_parameters_are_declared_with_description_and_range(live_run):
    assert 'error' not in live_run, live_run.get('error')
    lam, rate, inertia = live_run['describe']
    spec = params_mod.ALL_SPECS['control.stwca.z.lambda']
    assert lam.description and not lam.read_only
    assert lam.floating_point_range[0].from_value == spec.low
    assert lam.floating_point_range[0].to_value == spec.high
    assert '> 0' in lam.additional_constraints
    assert rate.read_only and rate.description  # structural
    assert inertia.read_only and '3 doubles' in inertia.additional_constraints


def test_runtime_set_good_gain_takes_effect_next_tick(live_run):
    assert 'error' not in live_run, live_run.get('error')
    assert live_run['set']['good'].successful
    assert live_run['get']['good'] == NEW_LAMBDA
    tr = live_run['trace']
    p = _params()
    # the first state integrated with the new gain's command: where a batch run without
    # the change first departs from the graph's (stepped only that far; the rest of it
    # would not be read)
    plain, first = Simulation(p), None
    for _ in range(len(tr['q'])):
        plain.tick()
        row = plain.trace.n - 1
        if np.abs(tr['q'][row] - plain.trace.last('q')).max() > 0.0:
            first = row
            break
    assert first is not None, 'the new gain had no effect'
    assert first > 50
    # A batch run that changes the gain between ticks first-1 and first gives exactly the
    # graph's trajectory: the change took effect at one tick boundary, in full.
    p_new = dict(p, **{'control.stwca.z.lambda': NEW_LAMBDA})

    def switch(sim, k):
        if k == first - 1:
            sim.quad.set_params(p_new)
    again = _batch(p, LIVE_DURATION, switch).trace.arrays()
    assert np.abs(tr['q'] - again['q']).max() <= 1e-9
    assert np.abs(tr['v'] - again['v']).max() <= 1e-9


def test_live_changes_are_in_the_bag_as_parameter_events(live_run):
    """The bag holds the accepted parameter change, filed at the run's sim time.

    What flew is in the bag: the accepted change on /parameter_events (the rejected
    ones are not: a refused set publishes no event), filed at the run's sim time.
    """
    assert 'error' not in live_run, live_run.get('error')
    from uam_tools import bag
    changes = []
    for _, msgtype, t, data in bag.read_messages(live_run['bag'], '/parameter_events'):
        msg = bag.deserialize(msgtype, data)
        if msg.node == '/quad_controller':
            changes += [(p.name, p.value.double_value, t) for p in msg.changed_parameters]
    lam = [c for c in changes if c[0] == 'control.stwca.z.lambda']
    assert [c[1] for c in lam] == [NEW_LAMBDA], changes
    assert 0 < lam[0][2] <= LIVE_DURATION * 1e9  # sim time, inside the run


def test_documented_topics_reach_a_plain_subscriber(live_run):
    assert 'error' not in live_run, live_run.get('error')
    got = live_run['got']
    for topic, msgs in got.items():
        assert msgs, f'nothing received on {topic}'
    odom = got['/uam/odom'][-1]
    assert odom.header.frame_id == 'world' and odom.child_frame_id == 'base_link'
    js = got['/uam/joint_states'][-1]
    assert list(js.name) == ['q1', 'q2'] and len(js.position) == len(js.velocity) == 2
    ref = got['/uam/reference/base'][-1]
    assert len(ref.points) == 1 and ref.points[0].transforms[0].rotation.w > 0.0
    assert len(got['/uam/reference/arm'][-1].points[0].positions) == 2
    assert got['/uam/cmd/wrench'][-1].wrench.force.z > 0.0
    assert len(got['/uam/cmd/arm_effort'][-1].effort) == 2
    assert len(got['/uam/rotor_speeds'][-1].velocity) == 4
    diag = [s for a in got['/uam/diagnostics'] for s in a.status]
    z = [s for s in diag if s.name == 'quad_controller/z']
    assert z, [s.name for s in diag]
    keys = {kv.key for kv in z[-1].values}
    assert {'sigma', 'k1', 'k2'} <= keys  # K1, K2 of the loop
    inputs = [s for s in diag if s.name == 'quad_controller/inputs']
    assert inputs and {kv.key: float(kv.value) for kv in inputs[-1].values} == {
        'dropped_ticks': 0.0, 'off_grid': 0.0, 'malformed': 0.0}
    # stamps are on the tick grid, and the values are the run's (the sim and CLIK traces),
    # checked with conversions written here: the twist in the body frame, quaternions
    for topic in ('/uam/odom', '/uam/joint_states', '/uam/cmd/wrench', '/uam/reference/base'):
        assert all(_stamp_ns(m) % 1_000_000 == 0 for m in got[topic]), topic
    _check_topic_values(got, live_run['trace'], live_run['clik_trace'])


def _stamp_ns(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _rot_of_quat(o):
    x, y, z, w = o.x, o.y, o.z, o.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _check_topic_values(got, tr, clik):
    from test_equations_kinematics import fk, rx, ry, rz

    p = _params()
    k_of = {int(round(t * 1000)): i for i, t in enumerate(tr['t'])}
    ck_of = {int(k): i for i, k in enumerate(clik['k'])}
    checked = 0
    for m in got['/uam/odom'][-50:]:
        i = k_of[_stamp_ns(m) // 1_000_000]
        q, v = tr['q_true'][i], tr['v_true'][i]
        R = rz(q[3]) @ ry(q[4]) @ rx(q[5])
        pose, tw = m.pose.pose, m.twist.twist
        np.testing.assert_allclose([pose.position.x, pose.position.y, pose.position.z], q[:3],
                                   atol=1e-12)
        np.testing.assert_allclose(_rot_of_quat(pose.orientation), R, atol=1e-12)
        np.testing.assert_allclose([tw.linear.x, tw.linear.y, tw.linear.z], R.T @ v[:3],
                                   atol=1e-12)
        # body rates: R^T of the world angular velocity
        # psi_dot z + theta_dot Rz y + phi_dot Rz Ry x
        w_world = (v[3] * np.array([0, 0, 1.0]) + v[4] * rz(q[3])[:, 1]
                   + v[5] * (rz(q[3]) @ ry(q[4]))[:, 0])
        np.testing.assert_allclose([tw.angular.x, tw.angular.y, tw.angular.z], R.T @ w_world,
                                   atol=1e-12)
        checked += 1
    for m in got['/uam/joint_states'][-50:]:
        i = k_of[_stamp_ns(m) // 1_000_000]
        np.testing.assert_allclose(m.position, tr['q_true'][i][6:8], atol=0)
        np.testing.assert_allclose(m.velocity, tr['v_true'][i][6:8], atol=0)
        checked += 1
    for m in got['/uam/cmd/wrench'][-50:]:
        i = k_of[_stamp_ns(m) // 1_000_000]
        f, t = m.wrench.force, m.wrench.torque
        np.testing.assert_allclose([f.x, f.y, f.z, t.x, t.y, t.z],
                                   [0.0, 0.0, *tr['wrench_cmd'][i]], atol=0)
        checked += 1
    for m in got['/uam/cmd/arm_effort'][-50:]:
        i = k_of[_stamp_ns(m) // 1_000_000]
        np.testing.assert_allclose(m.effort, tr['effort'][i], atol=0)
    for m in got['/uam/rotor_speeds'][-50:]:
        # the speeds at t_k, published with the state: those set by the commands of t_k-1
        i = k_of[_stamp_ns(m) // 1_000_000]
        np.testing.assert_allclose(m.velocity, tr['rotor_speeds'][i - 1], atol=0)
    for m in got['/uam/disturbance']:
        f = m.wrench.force
        assert (f.x, f.y, f.z) == (0.0, 0.0, 0.0)  # nominal: no force
    for m in got['/uam/ee_pose'][-50:]:
        i = k_of[_stamp_ns(m) // 1_000_000]
        pos, R = fk(p, tr['q_true'][i])
        np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z],
                                   pos, atol=1e-12)
        np.testing.assert_allclose(_rot_of_quat(m.pose.orientation), R, atol=1e-12)
    for m in got['/uam/ee_desired'][-50:]:
        kd = clik['kappa_d'][ck_of[_stamp_ns(m) // 1_000_000]]
        np.testing.assert_allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z],
                                   kd[:3], atol=1e-12)
        np.testing.assert_allclose(_rot_of_quat(m.pose.orientation),
                                   rz(kd[5]) @ ry(kd[4]) @ rx(kd[3]), atol=1e-12)
    for m in got['/uam/reference/base'][-50:]:
        zr = clik['zeta_r'][ck_of[_stamp_ns(m) // 1_000_000]]
        tf = m.points[0].transforms[0]
        np.testing.assert_allclose([tf.translation.x, tf.translation.y, tf.translation.z],
                                   zr[:3], atol=0)
        np.testing.assert_allclose(_rot_of_quat(tf.rotation), rz(zr[3]), atol=1e-12)
        checked += 1
    for m in got['/uam/reference/arm'][-50:]:
        zr = clik['zeta_r'][ck_of[_stamp_ns(m) // 1_000_000]]
        np.testing.assert_allclose(m.points[0].positions, zr[4:6], atol=0)
    assert checked >= 100


# ---------------------------------------------------------------------------------------
# Faults

def _after(seconds, action):
    """on_started hook: `seconds` after the sim node started ticking, do `action(procs)`."""
    def on_started(procs, domain_id):
        log = (procs['sim_node'] if 'sim_node' in procs else procs['uam_container']).log

        def later():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                text = log.read_text(errors='replace') if log.exists() else ''
                # once tick 0 is answered (discovery done), in both modes: a real-time run
                # starts its wall clock then, and its 'real-time run: ' line comes before
                # discovery (a stop timed from it came at tick 89, not 300, on a loaded CI)
                if 'tick 0 answered' in text:
                    break
                time.sleep(0.05)
            time.sleep(seconds)
            action(procs)
        threading.Thread(target=later, daemon=True).start()
    return on_started


@pytest.mark.parametrize('isolated', [False, True], ids=['composed', 'isolated'])
def test_a_killed_plant_process_is_reported_as_killed(tmp_path, domain, isolated):
    """SIGKILL of the process driving the run ends it naming that process and the signal.

    SIGKILL of the process that drives the run (sim_node, or the container hosting it):
    the run ends naming it and the signal, not with the last line it happened to log.
    """
    driver = 'sim_node' if isolated else 'uam_container'
    with pytest.raises(graph.GraphError) as info:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=60.0, progress=False,
                        domain_id=domain, log_dir=tmp_path, timeout=120, json_out=None,
                        isolated=isolated, on_started=_after(2.0, lambda procs: os.killpg(
                            procs[driver].pid, signal.SIGKILL)))
    msg = str(info.value)
    assert msg.startswith(f'{driver} stopped (killed by SIGKILL) at sim t='), msg
    assert info.value.node == 'sim_node'
    if not isolated:
        assert 'hosting sim_node, clik_node, quad_controller, arm_controller' in msg


def test_killed_controller_ends_the_run_naming_it(tmp_path, domain):
    started = time.monotonic()
    procs_seen = {}

    def kill(procs):
        procs_seen.update(procs)
        os.killpg(procs['quad_controller'].pid, signal.SIGKILL)

    with pytest.raises(graph.GraphError) as info:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=60.0, progress=False,
                        domain_id=domain, log_dir=tmp_path, timeout=120, json_out=None,
                        isolated=True, on_started=_after(2.0, kill))
    assert info.value.node == 'quad_controller'
    assert 'quad_controller' in str(info.value) and 'SIGKILL' in str(info.value)
    assert time.monotonic() - started < 60
    for p in procs_seen.values():
        assert p.poll() is not None  # every process is gone


@pytest.mark.parametrize('silent', ['arm_controller', 'clik_node'])
def test_silent_node_times_out_naming_it(tmp_path, domain, silent):
    """A node that stops answering ends a lockstep run with the plant's one-line error.

    A node that stops answering (SIGSTOP: alive, silent) ends a lockstep run after the
    command timeout with the plant's one-line error naming it.
    """
    with pytest.raises(graph.GraphError) as info:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=60.0, progress=False,
                        domain_id=domain, log_dir=tmp_path, timeout=120, json_out=None,
                        node_params={'sim_node': {'command_timeout': 2.0}},
                        isolated=True,
                        on_started=_after(1.0, lambda procs: os.killpg(procs[silent].pid,
                                                                       signal.SIGSTOP)))
    msg = str(info.value)
    assert 'lockstep timeout' in msg and silent in msg, msg
    others = {'arm_controller', 'clik_node', 'quad_controller'} - {silent}
    assert not any(o in msg for o in others), msg
    assert info.value.node == silent


def test_a_paused_node_resumes_and_the_run_still_equals_batch(tmp_path, domain):
    """A controller paused for 1.2 s (SIGSTOP, then SIGCONT) holds the lockstep run.

    The plant re-sends the unanswered tick every resend_period (0.5 s): /clock, odometry
    and joints only. When the controller comes back the run goes on and ends equal to
    batch mode, bit for bit; the bag holds each re-sent state once more, nothing else twice.
    """
    from uam_runtime import cdr
    from uam_tools import bag

    def pause(procs):
        os.killpg(procs['quad_controller'].pid, signal.SIGSTOP)
        time.sleep(1.2)
        os.killpg(procs['quad_controller'].pid, signal.SIGCONT)
    rec, trace = tmp_path / 'run.mcap', tmp_path / 'trace.npz'
    r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=1.5, progress=False,
                        domain_id=domain, log_dir=tmp_path, timeout=120, json_out=None,
                        record=rec, trace_file=trace, isolated=True,
                        on_started=_after(0.3, pause))
    assert r['status'] == 'ok' and 2 <= r['resends'] <= 4, r['resends']  # 1.2 s / 0.5 s
    counts = dict(bag.check(rec).messages)
    ticks = 1500
    assert counts['/uam/odom'] == counts['/uam/joint_states'] == ticks + r['resends']
    for topic in ('/uam/ee_pose', '/uam/rotor_speeds', '/uam/disturbance'):
        assert counts[topic] == ticks, topic
    stamps = [cdr.read_odometry(d)[0] for *_, d in bag.read_messages(rec, ['/uam/odom'])]
    assert len(set(stamps)) == ticks
    np.testing.assert_array_equal(graph.load_trace(trace)['q'],
                                  _batch(_params(), 1.5).trace.arrays()['q'])


def test_plant_rejects_bad_commands(tmp_path, domain):
    """Stand in for quad_controller, sending NaN at tick 5 and a lateral force at tick 7.

    The test stands in for quad_controller: hover thrust, but NaN at tick 5 and a
    lateral force at tick 7. The plant keeps the last valid wrench, counts both, reports
    them in /uam/diagnostics and never integrates NaN.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    ctx = _rclpy_context(domain)
    node = rclpy.create_node('quad_controller', context=ctx)
    pub = node.create_publisher(WrenchStamped, '/uam/cmd/wrench', 10)
    per_ns = 1_000_000  # 1 kHz control
    hover = (2.0 + 0.2) * 9.81
    diags = []

    def answer(odom):
        k = (odom.header.stamp.sec * 10**9 + odom.header.stamp.nanosec) // per_ns
        m = WrenchStamped()
        m.header.stamp = odom.header.stamp
        m.wrench.force.z = math.nan if k == 5 else hover
        if k == 7:
            m.wrench.force.x = 1.0
        pub.publish(m)

    node.create_subscription(Odometry, '/uam/odom', answer, 10)
    # a stand-in subscribes to the state topics and /clock as the nodes do (the plant
    # waits for an expected node's odom and /clock subscriptions before tick 0)
    node.create_subscription(JointState, '/uam/joint_states', lambda m: None, 10)
    node.create_subscription(Clock, '/clock', lambda m: None, 10)
    node.create_subscription(DiagnosticArray, '/uam/diagnostics', diags.append, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    box = {}

    def run():
        try:
            box['r'] = graph.run_graph(
                CONFIG, 'nominal', 'stwca', duration=0.2, progress=False, domain_id=domain,
                log_dir=tmp_path, timeout=90, json_out=None, trace_file=tmp_path / 't.npz',
                nodes=('sim_node', 'clik_node', 'arm_controller'),
                node_params={'sim_node': {'diagnostics_period': 0.05}})
        except Exception as exc:  # noqa: BLE001
            box['e'] = exc
    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            ex.spin_once(timeout_sec=0.02)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert 'e' not in box, box.get('e')
    r = box['r']
    assert r['rejected_commands'] == {'wrench': 2, 'effort': 0}
    tr = graph.load_trace(tmp_path / 't.npz')
    assert np.isfinite(tr['q_true']).all() and np.isfinite(tr['wrench_cmd']).all()
    assert np.array_equal(tr['wrench_cmd'][5], tr['wrench_cmd'][4])  # the last valid one
    counts = [int(kv.value) for a in diags for s in a.status if s.name == 'sim_node/commands'
              for kv in s.values if kv.key == 'rejected_wrench']
    assert counts and max(counts) >= 1, counts


def test_realtime_mode_latency_and_stale_failsafe(tmp_path, domain, monkeypatch):
    """In real time, a stopped quad controller's wrench goes stale and the run says so.

    Real time at 0.5x with control at 200 Hz; the quad controller is stopped 3 s after
    the run starts ticking (the run lasts 4 s of wall time): its wrench goes stale and the
    plant holds the failsafe, hover thrust of the UAV and links (README), until the end.
    """
    # The stopped controller never acknowledges the plant's last states: the plant's wait
    # for its readers (uam_runtime.process, for a recorder's sake; this run records
    # nothing) would last until Fast DDS drops the silent reader, its 20 s lease, and this
    # test runs alone (conftest.WALL_CLOCK_TESTS). One second is plenty.
    monkeypatch.setenv('UAM_ACK_BUDGET', '1')
    rates = tmp_path / 'rates.yaml'
    rates.write_text('/**:\n  ros__parameters:\n    rates:\n      control: 200.0\n')
    trace = tmp_path / 'trace.npz'
    r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=2.0, lockstep=False,
                        extra_params=[rates], progress=False, domain_id=domain,
                        log_dir=tmp_path / 'logs', timeout=90, json_out=None,
                        trace_file=trace,
                        node_params={'sim_node': {'real_time_factor': 0.5,
                                                  'stale_command_age': 0.05}},
                        isolated=True, on_started=_after(3.0, lambda procs: os.killpg(
                            procs['quad_controller'].pid, signal.SIGSTOP)))
    assert r['mode'] == 'graph-realtime'
    assert r['real_time_factor'] == pytest.approx(0.5, rel=0.1)
    tick_ms = 5.0 / 0.5  # a 5 ms control period at half real time: 10 ms of wall time
    lat = r['command_latency_ms']
    # a sample per command received: at most the arm controller's 400 and the quad
    # controller's until it was stopped (fewer when a loaded machine makes a controller
    # answer only the newest of several states)
    got = r['commands_received']
    assert lat['samples'] == got['wrench'] + got['effort']
    assert 100 < got['effort'] <= 400 and 0 < got['wrench'] < 350
    assert 0.0 < lat['p50'] <= lat['p95'] <= lat['max']
    assert lat['p50'] < tick_ms  # commands come within a tick of their state
    assert 0.0 < lat['jitter'] < tick_ms  # the spread is measured, and below a tick
    tr = graph.load_trace(trace)
    p = _params(rates)
    hover = np.array([(p['uav.mass'] + 2 * p['arm.link_mass']) * p['gravity'], 0, 0, 0])
    failsafe = np.all(tr['wrench_cmd'] == hover, axis=1)
    n = len(failsafe)
    assert n == 400
    # the last run of failsafe ticks reaches the end (the controller never came back)
    first = n - int(np.argmin(failsafe[::-1]))
    assert failsafe[first:].all() and 100 < first < n - 50, first
    # before it, the controller's own commands (never exactly hover thrust once the helix
    # moves; at t = 0 from rest STWCA's command is exactly hover thrust)
    start = int(np.argmin(failsafe))
    # (the wall clock starts once tick 0 is answered by both controllers: the first
    # answer is not late even when the CLIK -> controller link is discovered last)
    assert start < 5 and not failsafe[start:first].any(), (start, first)
    by_channel = r['failsafe_ticks_by_channel']
    assert n - first <= by_channel['wrench'] <= n - first + start, by_channel
    # (the arm's channel may go stale too on a loaded machine: counted in the total)
    assert max(by_channel.values()) <= r['failsafe_ticks'] <= sum(by_channel.values())
    # a flight that ended on the failsafe is not the controller's: the run says so
    assert r['status'] == 'degraded'
    assert any(f'{r["failsafe_ticks"]} of {n} ticks flew on the failsafe' in p
               for p in r['problems']), r['problems']
    # the failsafe is within the rotors' reach: applied as held
    np.testing.assert_allclose(tr['wrench'][first:], np.tile(hover, (n - first, 1)),
                               rtol=1e-12, atol=1e-12)
    log = (tmp_path / 'logs' / 'sim_node.log').read_text()
    assert 'stale' in log and 'failsafe hover thrust' in log


def _console_scripts():
    """{(package, executable): 'module:function'} from every package's setup.py, by ast."""
    import ast
    out = {}
    for setup in (ROOT / 'src').glob('*/setup.py'):
        tree = ast.parse(setup.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for k, v in zip(node.keys, node.values):
                    if isinstance(k, ast.Constant) and k.value == 'console_scripts':
                        for item in v.elts:
                            name, _, target = item.value.partition('=')
                            out[setup.parent.name, name.strip()] = target.strip()
    return out


def _stub_launch(monkeypatch):
    """Install minimal stand-ins for launch and launch_ros that record what is built.

    Minimal stand-ins for launch and launch_ros (not on PyPI): they record what the
    launch file builds, so that its structure can be checked without a ROS install.
    """
    import types

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    mods = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.event_handlers', 'launch.events',
        'launch.substitutions', 'launch_ros', 'launch_ros.actions')}
    mods['launch'].LaunchDescription = type('LaunchDescription', (Action,), {})
    for name in ('DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction', 'RegisterEventHandler'):
        setattr(mods['launch.actions'], name, type(name, (Action,), {}))
    mods['launch.event_handlers'].OnProcessExit = type('OnProcessExit', (Action,), {})
    mods['launch.events'].Shutdown = type('Shutdown', (Action,), {})
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch_ros.actions'].Node = type('Node', (Action,), {})
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)


@pytest.mark.parametrize('composed', ['true', 'false'])
def test_launch_file_starts_the_four_nodes_with_the_run_parameters(monkeypatch, composed):
    import ast
    import runpy

    import yaml

    launch = ROOT / 'src' / 'uam_sim_node' / 'launch' / 'uam_sil.launch.py'
    ast.parse(launch.read_text(), str(launch))  # valid Python
    _stub_launch(monkeypatch)
    ns = runpy.run_path(str(launch))
    desc = ns['generate_launch_description']()
    actions = desc.args[0]
    declared = {a.args[0]: a.kwargs['default_value'] for a in actions
                if type(a).__name__ == 'DeclareLaunchArgument'}
    assert set(declared) == {'scenario', 'controller', 'config_dir', 'lockstep', 'duration',
                             'composed'}
    assert declared['scenario'] == 'nominal' and declared['controller'] == 'stwca'
    assert declared['lockstep'] == 'true' and declared['composed'] == 'true'
    assert Path(declared['config_dir'], 'uam.yaml').is_file()  # the repository's config
    [opaque] = [a for a in actions if type(a).__name__ == 'OpaqueFunction']
    context = dict(declared, scenario='tip_mass', controller='pid', duration='4.5',
                   lockstep='false', composed=composed, config_dir=str(CONFIG))
    made = opaque.kwargs['function'](context)
    nodes = [a for a in made if type(a).__name__ == 'Node']
    [stop] = [a for a in made if type(a).__name__ == 'RegisterEventHandler']
    files = [str(f) for f in params_mod.config_files(CONFIG, 'tip_mass', 'pid')]
    scripts = _console_scripts()
    for node in nodes:  # each runs a console script its package installs
        assert (node.kwargs['package'], node.kwargs['executable']) in scripts, node.kwargs
        assert node.kwargs['parameters'][:4] == files
    if composed == 'true':
        [container] = nodes
        assert (container.kwargs['package'], container.kwargs['executable']) == (
            'uam_runtime', 'uam_container')
        assert container.kwargs['arguments'] == [
            '--nodes', 'sim_node,clik_node,quad_controller,arm_controller']
        settings = container.kwargs['parameters'][4]
        target = container
    else:
        got = {n.kwargs['name']: (n.kwargs['package'], n.kwargs['executable']) for n in nodes}
        assert got == {'sim_node': ('uam_sim_node', 'sim_node'),
                       'clik_node': ('uam_clik_node', 'clik_node'),
                       'quad_controller': ('uam_control_node', 'quad_controller'),
                       'arm_controller': ('uam_control_node', 'arm_controller')}
        sim = next(n for n in nodes if n.kwargs['name'] == 'sim_node')
        assert all(len(n.kwargs['parameters']) == 4 for n in nodes if n is not sim)
        settings = sim.kwargs['parameters'][4]
        target = sim
    # the sim node's own settings: a section named after it, so no other node gets them
    doc = yaml.safe_load(Path(settings).read_text())
    assert doc == {'sim_node': {'ros__parameters': {'lockstep': False,
                                                    'scenario.duration': 4.5}}}
    Path(settings).unlink()
    # the launch ends when the process hosting the sim node exits
    handler = stop.args[0]
    assert handler.kwargs['target_action'] is target
    [emit] = handler.kwargs['on_exit']
    assert type(emit.kwargs['event']).__name__ == 'Shutdown'


def test_realtime_report_warns_when_commands_lag_a_tick(capsys):
    """The real-time summary says when the held commands are older than half a tick.

    The real-time summary says so when the held commands are older than half a tick
    (latency is wall time; a tick lasts control period / real-time factor of it).
    """
    base = {'scenario': 'nominal', 'controller': 'pid', 'plant': 'multibody',
            'pos_rmse': 0.1, 'pos_max': 0.2, 'rot_rmse': 0.01, 'rot_max': 0.02,
            'variation': {'U1': 1.0}, 'sim_time': 3.0, 'wall_time': 3.0,
            'steps_per_second': 1000.0, 'mode': 'graph-realtime', 'startup_time': 0.1,
            'rejected_commands': {'wrench': 0, 'effort': 0}, 'failsafe_ticks': 0,
            'control_period_ms': 1.0}
    lat = {'mean': 1.3, 'p50': 1.2, 'p95': 1.9, 'p99': 2.1, 'max': 2.6, 'jitter': 0.4,
           'samples': 3000}
    from uam_tools.results import print_result
    print_result({**base, 'real_time_factor': 1.0, 'command_latency_ms': lat}, False)
    out = capsys.readouterr().out
    assert 'warning: commands arrive 1.3 control periods' in out
    assert '1.200 ms p50, 2.100 ms p99, 2.600 ms max' in out
    print_result({**base, 'real_time_factor': 0.3, 'command_latency_ms': lat}, False)
    assert 'warning' not in capsys.readouterr().out  # a tick lasts 3.3 ms of wall time
