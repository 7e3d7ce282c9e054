"""Tests of tf2_msgs built into the venv (scripts/build_tf2_msgs.py) and /tf on DDS.

The ROS wheels have no tf2_msgs; scripts/setup.sh builds TFMessage from the wheels' rosidl
generators (docs/design.md section 11). Here: it imports, a TFMessage crosses DDS between two
processes with its values, and rclpy's serialization of it is the project's own CDR layout
(uam_runtime.visual) byte for byte outside the alignment padding.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_runtime import visual  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# (parent, child, translation xyz, rotation xyzw): frame names of 1..9 characters, so that
# the strings end at every alignment phase
FRAMES = [('world', 'base_link', (1.5, -2.25, 3.0), (0.0, 0.0, 0.6, 0.8)),
          ('base_link', 'l1', (0.0, 0.0, -0.05), (0.5, -0.5, 0.5, 0.5)),
          ('l1', 'end_eff', (0.1, 1e-9, -7.0), (0.0, 1.0, 0.0, 0.0)),
          ('', 'a', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]
NS = 12_345_678_901  # 12.345678901 s
# RIHS01 of tf2_msgs/msg/TFMessage in ROS 2 Jazzy (published; rosidl's golden-hash tests)
TF_MESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


def _tf2_msgs():
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as exc:
        pytest.fail(f'tf2_msgs does not import ({exc}): run scripts/setup.sh')
    return TFMessage


def _message(frames, ns):
    from geometry_msgs.msg import Quaternion, TransformStamped, Vector3
    from std_msgs.msg import Header
    from builtin_interfaces.msg import Time
    TFMessage = _tf2_msgs()
    sec, nsec = divmod(ns, 10**9)
    out = []
    for parent, child, xyz, q in frames:
        t = TransformStamped(header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=parent),
                             child_frame_id=child)
        t.transform.translation = Vector3(x=xyz[0], y=xyz[1], z=xyz[2])
        t.transform.rotation = Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
        out.append(t)
    return TFMessage(transforms=out)


def _padding(frames) -> set[int]:
    """The offsets of the alignment padding in a TFMessage's CDR (XCDR1, little endian).

    Laid out here from the rules, apart from uam_runtime.cdr: alignment counts from the end
    of the 4-byte encapsulation header; strings are uint32 length (with the NUL) + bytes.
    """
    pads, pos = set(), 4 + 4  # encapsulation header, then the sequence length

    def align(k):
        nonlocal pos
        while (pos - 4) % k:
            pads.add(pos)
            pos += 1

    for parent, child, _, _ in frames:
        align(4)
        pos += 8  # stamp
        for name in (parent, child):
            align(4)
            pos += 4 + len(name) + 1
        align(8)
        pos += 7 * 8
    return pads


def _fields(msg):
    return [(t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id, t.child_frame_id,
             t.transform.translation.x, t.transform.translation.y, t.transform.translation.z,
             t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
             t.transform.rotation.w) for t in msg.transforms]


@pytest.mark.parametrize('n', [1, 2, 4])
def test_rclpy_serializes_a_tfmessage_as_our_cdr(n):
    """serialize_message(TFMessage) is visual.TfTemplate's bytes outside the padding.

    Fast CDR leaves the alignment padding uninitialised (whatever the buffer held), which
    the project's writer zeroes: every other byte is equal, and each side reads the other's.
    """
    from rclpy.serialization import deserialize_message, serialize_message
    frames = FRAMES[:n]
    msg = _message(frames, NS)
    ours = visual.TfTemplate([(p, c) for p, c, _, _ in frames]).encode(
        NS, [(*xyz, *q) for _, _, xyz, q in frames])
    theirs = serialize_message(msg)
    assert len(theirs) == len(ours)
    pads = _padding(frames)
    assert all(ours[i] == 0 for i in pads)
    assert [i for i in range(len(ours)) if i not in pads and ours[i] != theirs[i]] == []
    assert _fields(deserialize_message(ours, type(msg))) == _fields(msg)
    assert struct.unpack_from('<d', theirs, len(theirs) - 8)[0] == frames[-1][3][3]


def test_the_build_is_up_to_date_and_installed_like_the_wheels():
    """--check says up to date quickly; the files sit where the wheels put std_msgs'."""
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, str(ROOT / 'scripts/build_tf2_msgs.py'), '--check'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert time.monotonic() - t0 < 5
    prefix = Path(sys.prefix)
    index = prefix / 'share/ament_index/resource_index'  # on AMENT_PREFIX_PATH (env.sh)
    assert 'msg/TFMessage.msg' in (index / 'rosidl_interfaces/tf2_msgs').read_text().split()
    assert (index / 'packages/tf2_msgs').is_file()
    for kind in ('generator_c', 'generator_py', 'typesupport_c', 'typesupport_fastrtps_c',
                 'typesupport_introspection_c'):
        assert (prefix / 'lib' / f'libtf2_msgs__rosidl_{kind}.so').is_file()
    import tf2_msgs
    pkg = Path(tf2_msgs.__file__).parent
    assert (pkg / 'tf2_msgs_s__rosidl_typesupport_c.so').is_file()
    assert (prefix / 'share/tf2_msgs/msg/TFMessage.msg').read_text().strip() == \
        'geometry_msgs/TransformStamped[] transforms'


PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage
    sys.path.insert(0, {tests!r})
    import test_tf_dds
    from uam_runtime import visual
    rclpy.init(domain_id={domain})
    node = rclpy.create_node('tf_dds_test_publisher')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(TFMessage, '/tf', qos)
    raw = node.create_publisher(TFMessage, '/tf_raw', qos)
    frames = test_tf_dds.FRAMES
    msg = test_tf_dds._message(frames, test_tf_dds.NS)
    data = visual.TfTemplate([(p, c) for p, c, _, _ in frames]).encode(
        test_tf_dds.NS + 1, [(*xyz, *q) for _, _, xyz, q in frames])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # until the test kills it
        pub.publish(msg)
        raw.publish(data)  # serialized bytes, as the plant publishes them
        time.sleep(0.05)
''')


def test_a_tfmessage_crosses_dds_between_two_processes(domain):
    """A TFMessage published in another process arrives here with the values sent.

    Both as a message object and as our serialized bytes (the plant's way).
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    TFMessage = _tf2_msgs()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    code = PUBLISHER.format(tests=str(ROOT / 'tests'), domain=domain)
    proc = subprocess.Popen([sys.executable, '-c', code], env=env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('tf_dds_test_subscriber', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: dict = {'/tf': [], '/tf_raw': []}
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for topic, box in got.items():
            node.create_subscription(TFMessage, topic, box.append, qos)
        deadline = time.monotonic() + 60
        while (not all(got.values()) and time.monotonic() < deadline
               and proc.poll() is None):
            ex.spin_once(timeout_sec=0.05)
        assert all(got.values()), (got, proc.poll(),
                                   proc.stdout.read().decode() if proc.poll() is not None
                                   else '')
        sec, nsec = divmod(NS, 10**9)
        want = [(sec, nsec, p, c, *xyz, *q) for p, c, xyz, q in FRAMES]
        assert _fields(got['/tf'][0]) == want
        assert _fields(got['/tf_raw'][0]) == [(sec, nsec + 1, *w[2:]) for w in want]
        # (an endpoint can be discovered before its participant's node names: asked again
        # until the name is known, as `ros2 topic info` would be)
        _spin_until(ex, lambda: [i.node_name for i in node.get_publishers_info_by_topic(
            '/tf')] == ['tf_dds_test_publisher'], 10)
        (info,) = node.get_publishers_info_by_topic('/tf')
        assert info.topic_type == 'tf2_msgs/msg/TFMessage'
        # the type hash a ROS install's tf2_msgs announces (rosidl's RIHS01 of the type)
        assert str(info.topic_type_hash) == TF_MESSAGE_HASH
        assert info.node_name == 'tf_dds_test_publisher'
    finally:
        _close(ex, node, ctx)
        if proc.poll() is None:
            os.killpg(proc.pid, 15)
        proc.wait(30)
        proc.stdout.close()


def test_padding_offsets_match_the_layout():
    """The test's padding map: a known case by hand ('world' -> 'base_link', one frame)."""
    # after the header (4) and n (4): stamp 8..15, 'world\\0' len at 16, bytes 20..25,
    # pad 26..27, 'base_link\\0' len at 28, bytes 32..41, pad 42..43 (to 8 from byte 4)
    assert _padding(FRAMES[:1]) == {26, 27, 42, 43}


def _close(executor, node, ctx) -> None:
    """Shut a test's executor, node and rclpy context down (in that order)."""
    import rclpy

    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _spin_until(executor, done, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def _stamp(header) -> int:
    return header.stamp.sec * 10**9 + header.stamp.nanosec


@pytest.mark.parametrize('mode', ['composed', 'isolated'])
def test_a_run_publishes_tf_on_dds(mode, domain):
    """While a run goes on, /tf reaches a reader here; /tf_static a reader that comes late.

    The plant's chain world -> base_link -> link1 -> link2 -> end_effector (with
    /tf_static) equals /uam/ee_pose at each /tf stamp to 1e-9, the CLIK's world ->
    end_effector_desired is /uam/ee_desired; the stamps are on the 100 Hz grid
    (uam_runtime.visual.TF_PERIOD). The run's status stays ok (TF on DDS is not counted
    against the bag).
    """
    import threading

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from test_tf import _matrix
    from uam_core import urdf
    from uam_runtime import topics
    from uam_tools import graph
    TFMessage = _tf2_msgs()

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('uam_tf_viewer', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    moving: dict[int, dict] = {}
    poses: dict[str, dict[int, np.ndarray]] = {topics.TOPIC_EE_POSE: {},
                                               topics.TOPIC_EE_DESIRED: {}}

    def on_tf(msg):
        for t in msg.transforms:
            frames = moving.setdefault(_stamp(t.header), {})
            key = (t.header.frame_id, t.child_frame_id)
            assert key not in frames, key
            frames[key] = _matrix(t.transform)

    def on_pose(topic, msg):
        p, q = msg.pose.position, msg.pose.orientation
        M = np.eye(4)
        M[:3, :3] = topics.rotation_from_quat(q.x, q.y, q.z, q.w)
        M[:3, 3] = (p.x, p.y, p.z)
        poses[topic][_stamp(msg.header)] = M

    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(TFMessage, '/tf', on_tf, reliable)
    for topic in poses:
        node.create_subscription(PoseStamped, topic, lambda m, _t=topic: on_pose(_t, m),
                                 reliable)
    box: dict = {}
    stop = threading.Event()

    def run():
        try:
            # long enough for two discoveries on a loaded machine (up to 3 s each seen):
            # the /tf reader's, then the late /tf_static reader's while the run goes on;
            # stopped (as on Ctrl-C) once 2 s of frames are in (200 stamps, the
            # chain checked at each)
            box['result'] = graph.run_graph(ROOT / 'config', 'nominal', 'stwca',
                                            duration=60.0, progress=False, domain_id=domain,
                                            json_out=None, isolated=mode == 'isolated',
                                            stop=stop)
        except Exception as exc:  # noqa: BLE001 - reported below
            box['error'] = exc

    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    try:
        assert _spin_until(ex, lambda: len(moving) > 5 or not runner.is_alive(), 120) \
            and moving, ('no /tf while the run went on', box)
        static = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(TFMessage, '/tf_static', static.append, latched)
        assert _spin_until(ex, lambda: static, 20), 'no /tf_static for a late reader'
        assert runner.is_alive(), 'the run ended before the late /tf_static reader'
        _spin_until(ex, lambda: [i.node_name for i in node.get_publishers_info_by_topic(
            '/tf_static')] == ['sim_node'], 10)  # (the node name can come after the endpoint)
        infos = node.get_publishers_info_by_topic('/tf_static')
        frames_in_2s = int(2.0 / visual.TF_PERIOD)
        assert _spin_until(ex, lambda: len(moving) >= frames_in_2s or not runner.is_alive(),
                           120) and runner.is_alive(), ('the run ended early', box)
        stop.set()
        _spin_until(ex, lambda: not runner.is_alive(), 60)
        ex.spin_once(timeout_sec=0.5)  # what is still on its way
    finally:
        stop.set()
        _close(ex, node, ctx)
        runner.join(120)
    assert not runner.is_alive()
    # stopped by the test, and by nothing else before (it was alive with 2 s of frames in)
    assert isinstance(box.get('error'), graph.GraphInterrupted), box
    assert len(moving) >= frames_in_2s
    assert [i.node_name for i in infos] == ['sim_node']
    assert infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    (msg,) = static
    fixed = {(t.header.frame_id, t.child_frame_id): _matrix(t.transform)
             for t in msg.transforms}
    assert set(fixed) == {('base_link', r) for r in urdf.ROTORS} | {('link2', 'end_effector')}
    step = int(round(visual.TF_PERIOD * 1e9))
    assert all(ns % step == 0 for ns in moving)
    chain = {('world', 'base_link'), ('base_link', 'link1'), ('link1', 'link2')}
    desired = ('world', visual.DESIRED_FRAME)
    ee, ee_desired = poses[topics.TOPIC_EE_POSE], poses[topics.TOPIC_EE_DESIRED]
    checked = {'plant': 0, 'clik': 0}
    worst = 0.0
    for ns, frames in moving.items():
        assert set(frames) <= chain | {desired}, frames.keys()
        if chain <= set(frames) and ns in ee:
            M = (frames['world', 'base_link'] @ frames['base_link', 'link1']
                 @ frames['link1', 'link2'] @ fixed['link2', 'end_effector'])
            worst = max(worst, np.abs(M - ee[ns]).max())
            checked['plant'] += 1
        if desired in frames and ns in ee_desired:
            np.testing.assert_allclose(frames[desired], ee_desired[ns], atol=1e-15)
            checked['clik'] += 1
    assert worst < 1e-9
    assert min(checked.values()) > 50, checked  # of the run's 200 stamps and more


def test_replay_offers_the_latched_topics_transient_local(tmp_path, domain):
    """`uam replay` offers /tf_static and /robot_description as they were recorded.

    Transient local (as tf2's static broadcaster and robot_state_publisher offer them): a
    reader that asks for transient local (tf2's static listener, RViz's robot model) gets
    them; a volatile offer would match no such reader.
    """
    _tf2_msgs()
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from uam_core import params as params_mod
    from uam_core.schedule import Simulation
    from uam_tools import bag
    from uam_tools.batch_bag import record_batch

    path = tmp_path / 'visual.mcap'
    p = params_mod.load(params_mod.config_files(ROOT / 'config', 'nominal', 'pid'))
    sim = Simulation(p)
    rec = record_batch(sim, path, visual=True)
    sim.run(0.2)
    rec.close()
    assert bag.info(path)['topics']['/tf_static']['qos'][0]['durability'] == 'transient_local'
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': str(domain)}
    replay = subprocess.Popen([str(ROOT / '.venv' / 'bin' / 'uam'), 'replay', str(path),
                               '--rate', '0.2', '--wait', '10'], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('latched_reader', context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    from tf2_msgs.msg import TFMessage
    got = {'static': [], 'description': []}
    try:
        node.create_subscription(TFMessage, '/tf_static', got['static'].append, latched)
        node.create_subscription(String, '/robot_description', got['description'].append,
                                 latched)
        assert _spin_until(ex, lambda: all(got.values()), 40), (
            got, replay.poll(), replay.stderr.read() if replay.poll() is not None else '')
    finally:
        _close(ex, node, ctx)
        if replay.poll() is None:
            os.killpg(replay.pid, 9)
        replay.wait(30)
    from uam_core.physical import PhysicalParams
    from uam_core.urdf import robot_description
    # the URDF of the run's parameters, as recorded (one message, transient local)
    urdf_text = robot_description(PhysicalParams.from_params(p))
    assert [m.data for m in got['description']] == [urdf_text]
    assert {t.child_frame_id for t in got['static'][0].transforms}
