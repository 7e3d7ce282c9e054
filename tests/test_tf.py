"""Tests of TF and the robot description in batch bags.

TF and the robot description in batch bags: the bytes, the schemas, the QoS, and the
chain world -> end effector against /uam/ee_pose.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from uam_core import urdf
from uam_core.model import PhysicalParams
from uam_core.tf_frames import TfTree, Transform
from uam_runtime import topics
from uam_tools import bag, tf_wire

DURATION = 1.2  # s: three desired-path markers (0, 0.5, 1.0 s)


def _rosbags_tf(transforms, ns):
    ts = bag.typestore()
    T = ts.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
    msgs = []
    for x in transforms:
        msgs.append(T['geometry_msgs/msg/TransformStamped'](
            header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=x.parent),
            child_frame_id=x.child,
            transform=T['geometry_msgs/msg/Transform'](
                translation=T['geometry_msgs/msg/Vector3'](*x.translation),
                rotation=T['geometry_msgs/msg/Quaternion'](*x.rotation))))
    return bytes(ts.serialize_cdr(T['tf2_msgs/msg/TFMessage'](transforms=msgs),
                                  'tf2_msgs/msg/TFMessage'))


@pytest.mark.parametrize('names', [('world', 'base_link'), ('a', 'bc'), ('map', 'x' * 7),
                                   ('', 'end_effector')])
def test_tf_bytes_are_rosbags_serialization(names):
    rng = np.random.default_rng(len(names[1]))
    xs = [Transform(names[0], names[1], tuple(rng.normal(size=3)), tuple(rng.normal(size=4))),
          Transform(names[1], 'link' + names[0], tuple(rng.normal(size=3)),
                    tuple(rng.normal(size=4)))]
    for ns in (0, 1_234_567_891, 30 * 10**9 - 1):
        assert tf_wire.tf_message(ns, xs) == _rosbags_tf(xs, ns)
    # a template reused: each encode is the message of its own values
    t = tf_wire.TfTemplate([(x.parent, x.child) for x in xs])
    t.encode(5, [(0.0,) * 7] * 2)
    assert t.encode(7, [(*x.translation, *x.rotation) for x in xs]) == _rosbags_tf(xs, 7)
    with pytest.raises(ValueError, match='1 transforms for 2 frames'):
        t.encode(0, [(0.0,) * 7])


def test_string_bytes_are_rosbags_serialization():
    ts = bag.typestore()
    for text in ('', 'a', '<robot name="ü"/>\n'):
        msg = ts.types['std_msgs/msg/String'](data=text)
        assert tf_wire.string_message(text) == bytes(ts.serialize_cdr(msg, 'std_msgs/msg/String'))


@pytest.fixture(scope='module')
def visual_bag(tmp_path_factory):
    from uam_core import params
    from uam_core.schedule import Simulation
    from uam_tools.batch_bag import record_batch
    from conftest import CONFIG
    path = tmp_path_factory.mktemp('tf') / 'run.mcap'
    # the tip-mass scenario: the arm swings further; the plant's payload is not a frame
    sim = Simulation(params.load(params.config_files(CONFIG, 'tip_mass', 'pid')))
    rec = record_batch(sim, path, visual=True)
    sim.run(DURATION)
    rec.close()
    return path, sim


def _matrix(tr):
    M = np.eye(4)
    M[:3, :3] = topics.rotation_from_quat(tr.rotation.x, tr.rotation.y, tr.rotation.z,
                                          tr.rotation.w)
    M[:3, 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
    return M


def test_tf_chain_equals_ee_pose_at_every_stamp(visual_bag):
    """Composed from the recorded /tf and /tf_static (decoded by rosbags, not by us)."""
    path, sim = visual_bag
    assert_tf_chain(path, sim.k)


def assert_tf_chain(path, ticks: int, every: int = 1) -> None:
    """Check the bag's /tf chain world -> end effector against /uam/ee_pose.

    The bag at `path` has /uam/ee_pose at `ticks` stamps and /tf (in one message or
    several) at every `every`-th of them from the first, whose chain world -> base_link ->
    link1 -> link2 -> end_effector (with /tf_static) equals /uam/ee_pose to 1e-9, and whose
    world -> end_effector_desired is /uam/ee_desired.
    """
    static, moving, ee, desired = {}, {}, {}, {}
    for topic, msgtype, _, data in bag.read_messages(path, ['/tf', '/tf_static',
                                                            '/uam/ee_pose', '/uam/ee_desired']):
        msg = bag.deserialize(msgtype, data)
        if topic in ('/uam/ee_pose', '/uam/ee_desired'):
            ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            p, q = msg.pose.position, msg.pose.orientation
            M = np.eye(4)
            M[:3, :3] = topics.rotation_from_quat(q.x, q.y, q.z, q.w)
            M[:3, 3] = (p.x, p.y, p.z)
            (ee if topic == '/uam/ee_pose' else desired)[ns] = M
            continue
        for t in msg.transforms:
            ns = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
            key = (t.header.frame_id, t.child_frame_id)
            if topic == '/tf_static':
                static[key] = _matrix(t.transform)
            else:
                frames = moving.setdefault(ns, {})
                assert key not in frames, f'{key} twice at {ns} ns'
                frames[key] = _matrix(t.transform)
    assert set(static) == {('base_link', r) for r in urdf.ROTORS} | {('link2', 'end_effector')}
    assert len(ee) == ticks and sorted(moving) == sorted(ee)[::every]
    worst = 0.0
    chain = {('world', 'base_link'), ('base_link', 'link1'), ('link1', 'link2')}
    for ns, frames in moving.items():
        assert set(frames) == chain | {('world', 'end_effector_desired')}, ns
        M = (frames['world', 'base_link'] @ frames['base_link', 'link1']
             @ frames['link1', 'link2'] @ static['link2', 'end_effector'])
        worst = max(worst, np.abs(M - ee[ns]).max())
        # the desired end-effector frame is kappa_d as /uam/ee_desired carries it
        np.testing.assert_allclose(frames['world', 'end_effector_desired'], desired[ns],
                                   atol=1e-15)
    assert worst < 1e-9


def test_tf_tree_is_the_models_kinematics_at_random_states(load):
    """Joint angles and attitudes far from the recorded ones, tilted axes and links."""
    import dataclasses
    from uam_core.kinematics import Kinematics
    from uam_core.model import UamModel
    from uam_core.signals import quat_from_euler
    phys = PhysicalParams.from_params(load())
    other = dataclasses.replace(phys, arm=dataclasses.replace(
        phys.arm, joint1_axis=(0.0, 2.0, 1.0), link_direction=(0.2, 0.1, -1.0),
        base_offset=(0.02, -0.01, -0.05)))
    rng = np.random.default_rng(11)
    for ph in (phys, other):
        tree, kin = TfTree(ph), Kinematics(UamModel(ph))
        static = {(x.parent, x.child): x for x in tree.static}
        for _ in range(100):
            q = rng.uniform(-1.5, 1.5, size=8)
            quat = quat_from_euler(q[5], q[4], q[3])  # phi, theta, psi
            M = np.eye(4)
            for x in tree.transforms(q[:3], quat, q[6:]) + [static['link2', 'end_effector']]:
                A = np.eye(4)
                A[:3, :3] = topics.rotation_from_quat(*x.rotation)
                A[:3, 3] = x.translation
                M = M @ A
            p, R = kin.ee_pose(q)
            np.testing.assert_allclose(M[:3, 3], p, atol=1e-12)
            np.testing.assert_allclose(M[:3, :3], R, atol=1e-12)


def test_visual_topics_schemas_qos_and_description(visual_bag, load):
    path, sim = visual_bag
    info = bag.info(path)
    tops = info['topics']
    assert tops['/tf']['type'] == tops['/tf_static']['type'] == 'tf2_msgs/msg/TFMessage'
    assert tops['/robot_description']['type'] == 'std_msgs/msg/String'
    assert (tops['/tf']['count'], tops['/tf_static']['count'],
            tops['/robot_description']['count']) == (sim.k, 1, 1)
    # the desired path: a line strip through the helix ahead, twice a second
    assert tops['/uam/desired_path']['type'] == 'visualization_msgs/msg/Marker'
    markers = [(ns, bag.deserialize(t, d)) for _, t, ns, d in
               bag.read_messages(path, ['/uam/desired_path'])]
    assert [ns for ns, _ in markers] == [0, 500_000_000, 1_000_000_000] and sim.k == 1200
    for ns, m in markers:
        assert m.type == m.LINE_STRIP and m.header.frame_id == 'world' and m.scale.x > 0
        pts = np.array([(p.x, p.y, p.z) for p in m.points])
        ahead = np.array([sim.clik.helix(ns * 1e-9 + 0.05 * i)[0][:3] for i in range(201)])
        np.testing.assert_allclose(pts, ahead, rtol=0, atol=1e-12)  # (on a 0.05 s grid)
    for topic in ('/tf_static', '/robot_description'):
        assert 'transient_local' in str(tops[topic]['qos']), tops[topic]['qos']
    assert 'volatile' in str(tops['/tf']['qos'])
    # ros2msg schema text of TFMessage with its dependencies, read by an independent decoder
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = 0
        for schema, channel, _, decoded in reader.iter_decoded_messages(topics=['/tf']):
            assert schema.name == 'tf2_msgs/msg/TFMessage' and schema.encoding == 'ros2msg'
            assert schema.data.decode() == bag.msgdef('tf2_msgs/msg/TFMessage')
            assert 'MSG: geometry_msgs/TransformStamped' in schema.data.decode()
            assert decoded.transforms[0].child_frame_id == 'base_link'
            n += 1
        assert n == sim.k
    # the description is the URDF of the run's parameters; every TF frame is one of its links
    (_, _, _, data), = bag.read_messages(path, ['/robot_description'])
    text = bag.deserialize('std_msgs/msg/String', data).data
    assert text == urdf.robot_description(PhysicalParams.from_params(sim.p))
    links = {e.get('name') for e in ET.fromstring(text).findall('link')}
    tree = TfTree(PhysicalParams.from_params(sim.p))
    children = {c for _, c in tree.moving_frames} | {x.child for x in tree.static}
    assert children == links  # every link placed exactly once, under world
    parents = {p for p, _ in tree.moving_frames} | {x.parent for x in tree.static}
    assert parents - links == {'world'}


def test_plain_batch_bags_stay_without_visual_topics(tmp_path):
    """`uam replay` of every topic needs a class per type; tf2_msgs is not in the wheels."""
    from uam_core import params
    from uam_core.schedule import Simulation
    from uam_tools.batch_bag import record_batch
    from conftest import CONFIG
    sim = Simulation(params.load(params.config_files(CONFIG, 'nominal', 'stwca')))
    rec = record_batch(sim, tmp_path / 'plain.mcap')
    sim.run(0.01)
    rec.close()
    assert set(bag.info(tmp_path / 'plain.mcap')['topics']) == set(topics.TOPICS)


def test_uam_batch_visual_records_the_visual_topics(tmp_path):
    from test_urdf import uam_command
    path = tmp_path / 'v.mcap'
    r = uam_command('batch', '--duration', '0.05', '--record', str(path), '--visual',
                    '--out', str(tmp_path / 'v.csv'), '--json')
    assert r.returncode == 0, r.stderr
    tops = bag.info(path)['topics']
    assert (tops['/tf']['count'], tops['/tf_static']['count'],
            tops['/robot_description']['count']) == (50, 1, 1)
    r = uam_command('batch', '--duration', '0.05', '--visual', '--out', str(tmp_path / 'w.csv'))
    assert r.returncode == 2 and '--visual' in r.stderr and '--record' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
