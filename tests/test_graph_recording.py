"""Tests of graph runs recorded to MCAP (issue 4).

Graph runs recorded to MCAP (issue 4): nothing lost, two readers, analysis equals batch,
the recorder killed by SIGTERM (file finalised) and by SIGKILL (prefix recoverable).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_runtime import cdr, topics  # noqa: E402
from uam_tools import bag, graph  # noqa: E402
from uam_tools.analysis import metrics_of  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
DURATION = 1.0


def _run(tmp_path, name, **kw):
    with graph.allocate_domain_id() as lease:
        return graph.run_graph(CONFIG, 'nominal', 'stwca', duration=DURATION, json_out=None,
                               progress=False, domain_id=lease.domain_id,
                               record=tmp_path / name, **kw)


@pytest.fixture(scope='module', params=['composed', 'isolated'])
def recorded(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(f'graph_bags_{request.param}')
    result = _run(tmp, 'run.mcap', isolated=request.param == 'isolated')
    assert result['process_mode'] == request.param
    return tmp / 'run.mcap', result


def test_nothing_published_is_missing(recorded):
    path, result = recorded
    published, recorded_counts = result['published'], result['recorded']
    assert set(published) == set(topics.TOPICS)
    assert published == recorded_counts
    in_bag = dict(bag.check(path).messages)
    # beside the graph's topics: the nodes' parameters, and (composed) TF and the URDF
    for extra in ('/parameter_events', '/tf', '/tf_static', '/robot_description'):
        in_bag.pop(extra, None)
    assert in_bag == recorded_counts
    assert result['status'] == 'ok' and result['problems'] == []
    assert bag.check(path).metadata['uam_run_status'] == {'complete': 'true', 'problems': '[]'}
    # every tick once, and a tick re-sent unanswered (tick 0 of a slow start, under load)
    # once more: the state the graph waits on, not the recorder's extras
    ticks, resends = int(DURATION * 1000), result['resends']
    assert recorded_counts['/uam/odom'] == recorded_counts['/uam/joint_states'] \
        == ticks + resends
    stamps = [cdr.read_odometry(data)[0] for *_, data in bag.read_messages(path, ['/uam/odom'])]
    assert len(set(stamps)) == ticks
    # the topics published only while someone subscribes: the recorder does
    for topic in ('/uam/ee_pose', '/uam/rotor_speeds', '/uam/disturbance'):
        assert recorded_counts[topic] == ticks, topic
    assert ticks <= recorded_counts['/uam/ee_desired'] <= ticks + resends


def test_two_readers_get_every_message_with_the_run_values(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    path, _ = recorded
    p = params_mod.load(params_mod.config_files(CONFIG, 'nominal', 'stwca'))
    sim = Simulation(p)
    sim.run(DURATION)
    trace = sim.trace.arrays()
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == '/uam/joint_states']
        q1 = {}  # per stamp: a re-sent tick's state comes twice, the same
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert q1.setdefault(stamp, msg.position[0]) == msg.position[0]
        q1 = [q1[s] for s in sorted(q1)]
    np.testing.assert_array_equal(q1, trace['q'][:, 6])  # graph == batch, bit for bit
    u4 = []
    with open(path, 'rb') as f:
        for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(topics=['/uam/cmd/wrench']):
            u4.append(m.wrench.torque.z)
    np.testing.assert_array_equal(u4, trace['wrench_cmd'][:, 3])


def test_analysis_of_graph_bag_equals_batch_bag(recorded, tmp_path):
    from uam_tools.batch_bag import record_batch
    path, _ = recorded
    p = params_mod.load(params_mod.config_files(CONFIG, 'nominal', 'stwca'))
    sim = Simulation(p)
    rec = record_batch(sim, tmp_path / 'batch.mcap')
    sim.run(DURATION)
    rec.close()
    g, b = metrics_of(path), metrics_of(tmp_path / 'batch.mcap')
    assert g['source'] == 'graph' and b['source'] == 'batch'
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max', 'samples'):
        assert g[key] == pytest.approx(b[key], rel=1e-9, abs=1e-15), key
    for k in g['variation']:
        assert g['variation'][k] == pytest.approx(b['variation'][k], rel=1e-9, abs=1e-15)


def _kill_recorder_when(sig, path: Path, size: int):
    """Signal the recorder once its file has grown past `size` bytes (a few chunks)."""
    def on_started(procs, domain_id):
        def later():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                if path.exists() and path.stat().st_size > size:
                    break
                time.sleep(0.01)
            procs[graph.RECORDER].signal(sig)
        threading.Thread(target=later, daemon=True).start()
    return on_started


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGKILL])
def test_recorder_killed_mid_run(tmp_path, sig):
    """The run ends with an error naming the recorder; the file keeps what was written."""
    path = tmp_path / 'cut.mcap'
    with graph.allocate_domain_id() as lease, pytest.raises(graph.GraphError) as err:
        # (30 s, of which the kill leaves a fraction: a composed graph runs several times
        # faster than real time, and a recorder stopped by SIGTERM first writes what its
        # readers hold for up to 2 s; with 10 s the graph could finish before it had exited)
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=30.0, json_out=None,
                        progress=False, domain_id=lease.domain_id, record=path,
                        on_started=_kill_recorder_when(sig, path, 300_000))
    assert err.value.node == graph.RECORDER and 'recorder' in str(err.value)
    report = bag.check(path)
    assert 0 < report.messages.get('/uam/odom', 0) < 30000, report.messages
    if sig == signal.SIGTERM:
        assert report.readable and report.summary_present  # finalised on SIGTERM
    else:
        assert not report.readable and report.message_count > 0  # prefix survives SIGKILL
        # no run status (the recorder never closed the bag): bag check says so
        from uam_tools.cli import run_status_line
        assert run_status_line(report.metadata).startswith('run: UNKNOWN: ')
