"""Batch runs recorded to MCAP: two independent readers, analysis, replay, bad input."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import CONFIG, ROOT
from uam_core import params
from uam_core.schedule import Simulation
from uam_runtime import topics
from uam_tools import bag
from uam_tools.analysis import AnalysisError, metrics_of, read_run
from uam_tools.batch_bag import record_batch

DURATION = 0.5


@pytest.fixture(scope='module')
def batch_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'nominal.mcap'
    p = params.load(params.config_files(CONFIG, 'nominal', 'stwca'))
    sim = Simulation(p)
    rec = record_batch(sim, path)
    result = sim.run(DURATION)
    rec.close()
    return path, sim, result


def test_every_topic_every_tick(batch_bag):
    path, sim, _ = batch_bag
    counts = bag.check(path).messages
    ticks = sim.k
    for topic in topics.TOPICS:
        expected = 2 * ticks if topic == '/uam/diagnostics' else ticks
        if topic == topics.TOPIC_DESIRED_PATH:  # every 0.5 s of sim time, from t = 0
            expected = (ticks - 1) // int(round(0.5 * sim.p['rates.control'])) + 1
        assert counts[topic] == expected, topic


def test_rosbags_anyreader_reads_every_message_with_values(batch_bag):
    from rosbags.highlevel import AnyReader
    path, sim, _ = batch_bag
    trace = sim.trace.arrays()
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == '/uam/odom']
        assert conns and conns[0].msgtype == 'nav_msgs/msg/Odometry'
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in reader.messages(connections=conns)]
        assert sum(1 for _ in reader.messages()) == bag.check(path).message_count
    np.testing.assert_array_equal(np.array(xs), trace['q'][:, 0])


def test_mcap_ros2_decoder_reads_the_schema_text(batch_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, sim, _ = batch_bag
    trace = sim.trace.arrays()
    u1 = []
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=['/uam/cmd/wrench']):
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            u1.append(decoded.wrench.force.z)
    np.testing.assert_array_equal(np.array(u1), trace['wrench_cmd'][:, 0])


def test_analysis_of_the_bag_equals_the_batch_metrics(batch_bag):
    path, _, result = batch_bag
    m = metrics_of(path)
    assert m['scenario'] == 'nominal' and m['controller'] == 'stwca' and m['complete']
    assert m['pos_rmse'] == pytest.approx(result['pos_rmse'], rel=1e-9, abs=1e-12)
    assert m['rot_rmse'] == pytest.approx(result['rot_rmse'], rel=1e-6, abs=1e-9)
    for k, v in result['variation'].items():
        assert m['variation'][k] == pytest.approx(v, rel=1e-9, abs=1e-12)


def test_run_metadata_is_stored(batch_bag):
    path, _, _ = batch_bag
    meta = bag.check(path).metadata['uam_run']
    assert meta['scenario'] == 'nominal' and meta['source'] == 'batch'
    assert json.loads(meta['parameters'])['uav.mass'] == 2.0
    assert re.fullmatch(r'[0-9a-f]{40}', meta['git_revision'])  # not 'unknown'


def _uam(*args):
    return subprocess.run([sys.executable, '-m', 'uam_tools.cli', *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=120,
                          env={**os.environ,
                               'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'})


def test_bad_inputs_give_one_line_errors(batch_bag, tmp_path):
    path, _, _ = batch_bag
    foreign = tmp_path / 'notes.mcap'
    foreign.write_text('not a bag\n')
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    cases = {str(tmp_path / 'missing.mcap'): 'no such file', str(foreign): 'not an MCAP file',
             str(empty): 'empty'}
    for f, words in cases.items():
        r = _uam('analyze', f)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count('\n') == 1 and words in r.stderr and f in r.stderr
        assert 'Traceback' not in r.stderr


def test_file_without_the_expected_topics(tmp_path):
    path = tmp_path / 'other.mcap'
    with bag.BagWriter(path) as w:
        w.add_topic('/chatter', 'std_msgs/msg/String')
        w.write_msg('/chatter', bag.typestore().types['std_msgs/msg/String'](data='hi'), 1)
    with pytest.raises(AnalysisError, match='no messages on /uam/ee_pose'):
        read_run(path)
    r = _uam('analyze', str(path))
    assert r.returncode == 2 and 'no messages on /uam/ee_pose' in r.stderr


def test_truncated_file_is_analysed_as_far_as_it_goes(batch_bag, tmp_path):
    path, _, _ = batch_bag
    cut = tmp_path / 'cut.mcap'
    data = path.read_bytes()
    cut.write_bytes(data[:len(data) * 2 // 3])
    warnings = []
    m = read_run(cut, warnings.append).metrics()
    assert warnings and 'recovered' in warnings[0]
    assert 0 < m['samples'] < int(DURATION * 1000)
    r = _uam('bag', 'check', str(cut))
    assert r.returncode == 1 and 'damaged' in r.stdout and 'recovered' in r.stdout
    r = _uam('analyze', str(cut), '--json')
    assert r.returncode == 0 and 'warning' in r.stderr
    assert json.loads(r.stdout)['complete'] is False


def test_replay_is_received_in_order_and_complete(batch_bag, domain):
    """A subscriber written against the documented topic and type gets every message."""
    path, sim, _ = batch_bag
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(domain),
           'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_tools'}
    probe = r'''
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from geometry_msgs.msg import WrenchStamped
rclpy.init(); n = rclpy.create_node("probe")
got = []
n.create_subscription(WrenchStamped, "/uam/cmd/wrench",
    lambda m: got.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.wrench.force.z)),
    QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
               history=HistoryPolicy.KEEP_LAST))
print("ready", flush=True)
end = time.time() + 20
while time.time() < end and len(got) < int(sys.argv[1]):
    rclpy.spin_once(n, timeout_sec=0.05)
print(repr(got), flush=True)
'''
    ticks = sim.k
    sub = subprocess.Popen([sys.executable, '-c', probe, str(ticks)], stdout=subprocess.PIPE,
                           text=True, env=env, start_new_session=True)
    try:
        assert sub.stdout.readline().strip() == 'ready'
        r = subprocess.run([sys.executable, '-m', 'uam_tools.cli', 'replay', str(path),
                            '--rate', '5', '--topics', '/uam/cmd/wrench', '--wait', '5'],
                           capture_output=True, text=True, env=env, timeout=60, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        out, _ = sub.communicate(timeout=30)
    finally:
        if sub.poll() is None:
            os.killpg(sub.pid, 9)
    got = eval(out.strip().splitlines()[-1])
    stamps = [s for s, _ in got]
    assert len(got) == ticks
    assert stamps == sorted(stamps) and stamps[0] == 0
    np.testing.assert_array_equal([u for _, u in got], sim.trace.arrays()['wrench_cmd'][:, 0])


def test_analysis_warns_when_the_summary_counts_more_than_the_file_holds(batch_bag,
                                                                         monkeypatch):
    path = batch_bag[0]
    real_info = bag.info

    def info(p):  # the statistics of a writer that lost a chunk
        out = real_info(p)
        out['topics']['/uam/ee_pose']['count'] += 1000
        return out
    monkeypatch.setattr(bag, 'info', info)
    warnings = []
    read_run(path, warnings.append)
    assert len(warnings) == 1 and 'summary counts' in warnings[0] and '/uam/ee_pose' in warnings[0]
    monkeypatch.setattr(bag, 'info', real_info)
    warnings.clear()
    read_run(path, warnings.append)
    assert warnings == []
