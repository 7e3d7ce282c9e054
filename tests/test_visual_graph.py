"""Tests of what the node graph shows a 3D viewer (issue 10, item 2).

What the node graph shows a 3D viewer (issue 10, item 2): /robot_description on DDS,
transient local, for a subscriber that comes late; the CLIK's desired path (a Marker line
strip) and desired end-effector frame; the TF chain of a graph bag against /uam/ee_pose.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.model import PhysicalParams  # noqa: E402
from uam_core.urdf import robot_description  # noqa: E402
from uam_runtime import topics, visual  # noqa: E402
from uam_tools import bag, graph, tf_wire  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'


@pytest.mark.parametrize('n, frame', [(201, 'world'), (1, 'map'), (3, 'abc')])
def test_marker_bytes_are_rosbags_serialization(n, frame):
    """The hand-laid Marker equals rosbags' serialization, also when reused."""
    rng = np.random.default_rng(n)
    t = visual.MarkerTemplate(n, frame=frame, width=0.02, rgba=(0.1, 0.2, 0.3, 0.4))
    t.encode(1, rng.normal(size=(n, 3)))
    for ns in (0, 1_234_567_891):
        pts = rng.normal(size=(n, 3))
        assert t.encode(ns, pts) == tf_wire.path_marker(ns, pts, frame=frame, width=0.02,
                                                        rgba=(0.1, 0.2, 0.3, 0.4))
    with pytest.raises(ValueError, match=f'for a marker of {n} x 3'):
        t.encode(0, np.zeros((n + 1, 3)))


def test_the_path_ahead_samples_each_point_once(load):
    """Consecutive markers share their common points and equal sampling every point anew.

    Consecutive markers (every 0.5 s) share 191 of their 201 points: sampled once each,
    the same as sampling every point anew; a new trajectory starts afresh.
    """
    from uam_core.clik import Clik

    class Counted:
        def __init__(self, trajectory):
            self.trajectory, self.calls = trajectory, 0

        def sample(self, t):
            self.calls += 1
            return self.trajectory.sample(t)

    helix = Clik(load(), 0.001).helix
    counted, ahead = Counted(helix), visual.PathAhead()
    for m in range(4):
        t = 500 * m * 0.001  # the CLIK's t_k of every 500th tick
        pts = np.array(ahead(counted, t))
        direct = np.array([helix.sample(t + dt)[0][:3] for dt in visual.PATH_AHEAD])
        np.testing.assert_allclose(pts, direct, rtol=0, atol=1e-12)
    assert counted.calls == 201 + 3 * 10
    other = Counted(helix)
    ahead(other, 1.5)
    assert other.calls == 201


def _context(domain_id):
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    return ctx


def _spin_until(executor, done, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


@pytest.mark.parametrize('mode', ['composed', 'isolated'])
def test_a_late_subscriber_gets_the_robot_description(mode, domain):
    """Subscribed late, a transient-local reader gets the URDF and a volatile one does not.

    Subscribed only once the plant has published (its /clock seen): a transient-local
    reader gets the URDF, a volatile one does not (what transient local is for).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    ctx = _context(domain)
    node = rclpy.create_node('uam_late_viewer', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    box: dict = {}
    stop = threading.Event()

    def run():
        try:
            # (60 s: longer than the readers' discoveries take, on a loaded machine too;
            # stopped as soon as the publisher has been looked at, while the run goes on)
            box['result'] = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=60.0,
                                            progress=False, domain_id=domain, json_out=None,
                                            isolated=mode == 'isolated', stop=stop)
        except Exception as exc:  # noqa: BLE001 - reported below
            box['error'] = exc

    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    try:
        clocks = []
        node.create_subscription(Clock, '/clock', clocks.append, 10)
        assert _spin_until(ex, lambda: clocks or not runner.is_alive(), 90) and clocks, box
        late, volatile = [], []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, '/robot_description', late.append, latched)
        node.create_subscription(String, '/robot_description', volatile.append,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        assert _spin_until(ex, lambda: late, 20), 'no /robot_description for a late reader'
        _spin_until(ex, lambda: False, 1.0)  # (time for anything else to come)
        # (the node name can be discovered after the endpoint: asked until known)
        _spin_until(ex, lambda: [i.node_name for i in node.get_publishers_info_by_topic(
            '/robot_description')] == ['sim_node'], 10)
        infos = node.get_publishers_info_by_topic('/robot_description')
        assert runner.is_alive()  # the run still goes on (the infos are of a live publisher)
        p = params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', 'stwca')))
        assert [m.data for m in late] == [robot_description(PhysicalParams.from_params(p))]
        assert volatile == []  # it was published once, before these readers existed
        (info,) = infos
        assert info.node_name == 'sim_node'
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    finally:
        stop.set()  # (the run ends as on Ctrl-C)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        runner.join(120)
    assert not runner.is_alive()
    # stopped by the test, and by nothing else before (it was alive at the checks)
    assert isinstance(box.get('error'), graph.GraphInterrupted), box


@pytest.fixture(scope='module')
def composed_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('visual_graph') / 'run.mcap'
    with graph.allocate_domain_id() as lease:
        r = graph.run_graph(CONFIG, 'tip_mass', 'pid', duration=1.2, progress=False,
                            domain_id=lease.domain_id, json_out=None, record=path)
    return path, r


def test_graph_bag_tf_chain_equals_ee_pose(composed_bag):
    """The plant's /tf of a composed run equals /uam/ee_pose at each of its stamps.

    The plant's /tf (100 Hz: every 10th of the 1200 ticks), composed (rosbags decodes
    it), equals /uam/ee_pose at each of its stamps, and the CLIK's world ->
    end_effector_desired of the same stamps /uam/ee_desired.
    """
    from test_tf import assert_tf_chain
    path, r = composed_bag
    assert r['status'] == 'ok', r['problems']
    assert_tf_chain(path, 1200, every=10)


def test_graph_bag_holds_the_desired_path(composed_bag):
    """Twice a second, a line strip through the next 10 s of the desired end-effector path.

    Twice a second, a line strip through the next 10 s of the desired end-effector path:
    its first point is /uam/ee_desired of its own tick, its tenth that of 0.5 s later.
    """
    path, r = composed_bag
    assert r['published'][topics.TOPIC_DESIRED_PATH] == 3
    assert r['recorded'] == r['published']
    desired = {}
    for _, msgtype, ns, data in bag.read_messages(path, [topics.TOPIC_EE_DESIRED]):
        p = bag.deserialize(msgtype, data).pose.position
        desired[ns] = (p.x, p.y, p.z)
    markers = [(ns, bag.deserialize(t, d)) for _, t, ns, d in
               bag.read_messages(path, [topics.TOPIC_DESIRED_PATH])]
    assert [ns for ns, _ in markers] == [0, 500_000_000, 1_000_000_000]
    for ns, m in markers:
        assert (m.type, m.action, m.ns, m.id) == (m.LINE_STRIP, m.ADD, 'uam', 0)
        assert m.header.frame_id == 'world' and m.scale.x > 0 and m.color.a == 1.0
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns
        pts = np.array([(q.x, q.y, q.z) for q in m.points])
        assert pts.shape == (201, 3)
        np.testing.assert_allclose(pts[0], desired[ns], atol=1e-12)
        if ns + 500_000_000 in desired:
            np.testing.assert_allclose(pts[10], desired[ns + 500_000_000], atol=1e-12)
    assert bag.info(path)['topics'][topics.TOPIC_DESIRED_PATH]['type'] == \
        'visualization_msgs/msg/Marker'


def test_isolated_bag_holds_the_desired_path(tmp_path, domain):
    """Isolated, the recorder takes the marker from DDS (one reader per topic)."""
    path = tmp_path / 'iso.mcap'
    r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=0.6, progress=False,
                        domain_id=domain, json_out=None, record=path, isolated=True)
    assert r['status'] == 'ok', r['problems']
    assert r['published'][topics.TOPIC_DESIRED_PATH] == 2 == \
        r['recorded'][topics.TOPIC_DESIRED_PATH]
    assert bag.check(path).messages[topics.TOPIC_DESIRED_PATH] == 2
