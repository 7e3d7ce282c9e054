"""The serialized messages the nodes publish and take (uam_runtime.cdr, uam_runtime.wire).

Written bytes are compared with rosbags' CDR serializer on the field descriptions of
uam_runtime.topics (what batch mode records) and read back by rclpy's deserializer; the
readers are fed what rclpy serializes from ordinary messages, with other frame ids and
names than ours, as a foreign publisher would send them.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation, measure  # noqa: E402
from uam_core.signals import encode_state  # noqa: E402
from uam_runtime import cdr, topics, wire  # noqa: E402
from uam_tools.bag import typestore  # noqa: E402

from test_graph import CONFIG  # noqa: E402


# rosbags message objects from the field trees: an independent serializer to compare with.

def to_rosbags(msgtype: str, tree: dict):
    """A rosbags message object from a nested dict of fields (topics.py)."""
    return _builder(msgtype)(tree)


@functools.lru_cache(maxsize=None)
def _builder(msgtype: str):
    """A function dict -> rosbags message for one type, made once from its field list."""
    ts = typestore()
    cls = ts.types[msgtype]
    _, fields = ts.fielddefs[msgtype]
    convs = tuple((name, _field_converter(node, spec)) for name, (node, spec) in fields)

    def build(tree):
        return cls(**{name: conv(tree[name]) for name, conv in convs})
    return build


def _field_converter(node, spec):
    kind = getattr(node, 'name', str(node))
    if kind == 'NAME':
        return _builder(spec)
    if kind == 'BASE':
        return _identity
    # SEQUENCE / ARRAY: spec = ((subnode, subspec), size)
    (subnode, subspec), _ = spec
    subkind = getattr(subnode, 'name', str(subnode))
    if subkind == 'BASE' and subspec[0] != 'string':
        dtype = {'float64': np.float64, 'float32': np.float32}.get(subspec[0])
        return lambda v: np.array(v, dtype=dtype)
    item = _field_converter(subnode, subspec)
    return lambda v: [item(x) for x in v]


def _identity(v):
    return v


def _rosbags_bytes(msgtype: str, tree: dict) -> bytes:
    return bytes(typestore().serialize_cdr(to_rosbags(msgtype, tree), msgtype))


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split('/')
    return getattr(__import__(f'{pkg}.msg', fromlist=[name]), name)


@pytest.fixture(scope='module')
def tick():
    """Return the signals of a real tick, 0.05 s into the nominal helix, stamped 50 ms."""
    p = params_mod.load(params_mod.config_files(CONFIG, 'nominal', 'stwca'))
    sim = Simulation(p)
    sim.run(0.05)
    pl = sim.plant
    odom, joints = encode_state(pl.q_full(), pl.v_full(), pl.effort)
    ref = sim.clik.step(measure(pl, 0.05))
    p_ee, R_ee = sim.kin.ee_pose(pl.q_full())
    return {'ns': 50_000_000, 'odom': odom, 'joints': joints, 'ref': ref, 'p_ee': p_ee,
            'R_ee': R_ee, 'wrench': pl.wrench, 'effort': pl.effort, 'speeds': pl.speeds,
            'diagnostics': sim.quad.diagnostics()}


def test_written_bytes_equal_rosbags_serialization_of_the_documented_fields(tick):
    w, ns, ref = wire.Wire(), tick['ns'], tick['ref']
    base, arm = w.refs(ref, ns)
    diag = topics.diagnostics_msg(ns, 'quad_controller', tick['diagnostics'])
    cases = [
        ('/clock', w.clock(ns), topics.clock_msg(ns)),
        ('/uam/odom', w.odom(tick['odom'], ns), topics.odom_msg(ns, tick['odom'])),
        ('/uam/joint_states', w.joints(tick['joints'], ns), topics.joints_msg(ns, tick['joints'])),
        ('/uam/reference/base', base, topics.reference_base_msg(ns, ref)),
        ('/uam/reference/arm', arm, topics.reference_arm_msg(ns, ref)),
        ('/uam/ee_desired', w.pose_euler(ref.kappa_d, ns), topics.ee_desired_msg(ns, ref.kappa_d)),
        ('/uam/ee_pose', w.pose_matrix(tick['p_ee'], tick['R_ee'], ns),
         topics.ee_pose_msg(ns, tick['p_ee'], tick['R_ee'])),
        ('/uam/cmd/wrench', w.wrench_cmd(tick['wrench'], ns),
         topics.wrench_msg(ns, tick['wrench'])),
        ('/uam/cmd/arm_effort', w.effort_cmd(tick['effort'], ns),
         topics.effort_msg(ns, tick['effort'])),
        ('/uam/rotor_speeds', w.rotor_speeds(tick['speeds'], ns),
         topics.rotor_msg(ns, tick['speeds'])),
        ('/uam/disturbance', w.world_force([1.5, 0.0, 0.0], ns),
         topics.force_msg(ns, [1.5, 0.0, 0.0])),
        ('/uam/diagnostics', wire.diagnostics_bytes(diag), diag),
        ('/uam/diagnostics', wire.controller_diagnostics(ns, 'quad_controller',
                                                         tick['diagnostics']), diag),
    ]
    for topic, data, tree in cases:
        msgtype = topics.TOPICS[topic]
        assert data == _rosbags_bytes(msgtype, tree), topic
        msg = deserialize_message(data, _msg_class(msgtype))  # rclpy reads them too
        if hasattr(msg, 'header'):
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, ns), topic


def test_templates_are_rewritten_every_tick(tick):
    """A template's old values never leak into the next message."""
    w = wire.Wire()
    first = w.wrench_cmd([1.0, 2.0, 3.0, 4.0], 1_000_000)
    second = w.wrench_cmd([5.0, 6.0, 7.0, 8.0], 2_000_000)
    assert wire.wrench_cmd_from_bytes(first).tolist() == [1.0, 2.0, 3.0, 4.0]
    assert wire.wrench_cmd_from_bytes(second).tolist() == [5.0, 6.0, 7.0, 8.0]
    assert cdr.stamp_ns(second) == 2_000_000
    with pytest.raises(ValueError, match='2 value blocks for 3 slots'):  # not a stale third
        cdr.joint_state(['q1', 'q2'], position=2, velocity=2, effort=2).encode(
            0, (1.0, 2.0), (3.0, 4.0))


def test_readers_take_what_ordinary_publishers_send():
    """Messages rclpy serialized with other frame ids and names decode to the same fields.

    rclpy-serialized messages with other frame ids and names (and whatever rclpy puts
    in the padding) decode to the same fields.
    """
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                     MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)
    from geometry_msgs.msg import Transform, Twist

    o = Odometry()
    o.header.stamp.sec, o.header.stamp.nanosec = 3, 250_000_000
    o.header.frame_id, o.child_frame_id = 'odom_frame_with_a_long_name', 'b'
    o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = 1.0, 2.0, 3.0
    o.pose.pose.orientation.w = 1.0
    o.pose.covariance[0] = 9.0
    o.twist.twist.linear.x, o.twist.twist.angular.z = 4.0, 5.0
    ns, od = wire.odom_from_bytes(serialize_message(o))
    assert ns == 3_250_000_000
    assert od.position == (1.0, 2.0, 3.0) and od.orientation == (0.0, 0.0, 0.0, 1.0)
    assert od.linear == (4.0, 0.0, 0.0) and od.angular == (0.0, 0.0, 5.0)

    j = JointState(name=['a', 'bb'], position=[1.0, 2.0], velocity=[3.0, 4.0])
    j.header.frame_id = 'x'
    _, joints = wire.joints_from_bytes(serialize_message(j))
    assert joints.position == (1.0, 2.0) and joints.velocity == (3.0, 4.0)
    assert joints.effort == (0.0, 0.0)  # effort optional in a state

    b = MultiDOFJointTrajectory(joint_names=['base_with_another_name'])
    tr = Transform()
    tr.translation.x, tr.rotation.z, tr.rotation.w = 1.5, math.sin(0.3), math.cos(0.3)
    vel, acc = Twist(), Twist()
    vel.linear.y, vel.angular.z, acc.linear.z, acc.angular.z = 2.0, 0.1, 3.0, 0.2
    b.points = [MultiDOFJointTrajectoryPoint(transforms=[tr], velocities=[vel],
                                             accelerations=[acc])]
    a = JointTrajectory(joint_names=['q1', 'q2'],
                        points=[JointTrajectoryPoint(positions=[0.1, 0.2], velocities=[0.3, 0.4],
                                                     accelerations=[0.5, 0.6])])
    ref = wire.refs_from_bytes(0.5, serialize_message(b), serialize_message(a))
    assert list(ref.zeta) == pytest.approx([1.5, 0.0, 0.0, 0.6, 0.1, 0.2], abs=1e-15)
    assert ref.zeta_dot == (0.0, 2.0, 0.0, 0.1, 0.3, 0.4)
    assert ref.zeta_ddot == (0.0, 0.0, 3.0, 0.2, 0.5, 0.6)
    only_base = wire.refs_from_bytes(0.5, serialize_message(b), None)
    assert np.isnan(only_base.zeta[4:]).all() and np.isfinite(only_base.zeta[:4]).all()

    m = WrenchStamped()
    m.wrench.force.z, m.wrench.torque.x = 21.0, 0.5
    assert wire.wrench_cmd_from_bytes(serialize_message(m)).tolist() == [21.0, 0.5, 0.0, 0.0]
    e = JointState(effort=[0.1, -0.2])  # no names: accepted
    assert wire.effort_cmd_from_bytes(serialize_message(e)).tolist() == [0.1, -0.2]


def test_reference_round_trip_is_what_batch_mode_computes_with(tick):
    ref = tick['ref']
    base, arm = wire.Wire().refs(ref, tick['ns'])
    back, wired = wire.refs_from_bytes(0.05, base, arm), ref.wire()
    for a, b in ((back.zeta, wired.zeta), (back.zeta_dot, wired.zeta_dot),
                 (back.zeta_ddot, wired.zeta_ddot)):
        assert np.array_equal(a, np.array(b))
        # floats, as batch mode's: a numpy element would make the controllers compute in
        # numpy scalars (slower, and not what batch mode runs)
        assert type(a) is tuple and all(type(x) is float for x in a)
    w = wire.Wire()
    assert wire.odom_from_bytes(w.odom(tick['odom'], 7))[1] == tick['odom']
    assert wire.joints_from_bytes(w.joints(tick['joints'], 7))[1] == tick['joints']


def test_bad_messages_raise_value_error_with_the_reason():
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    w = wire.Wire()
    good = w.odom(wire.Odometry((0.0,) * 3, (0.0, 0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3), 0)
    for bad, what in ((good[:60], 'truncated'), (b'\x00\x00\x00\x00' + good[4:], 'little-endian'),
                      (b'', 'little-endian')):
        with pytest.raises(ValueError, match=what):
            wire.odom_from_bytes(bad)
    with pytest.raises(ValueError, match='no point'):
        wire.refs_from_bytes(0.0, serialize_message(MultiDOFJointTrajectory()), None)
    m = WrenchStamped()
    m.wrench.force.z = math.nan
    with pytest.raises(ValueError, match='non-finite'):
        wire.wrench_cmd_from_bytes(serialize_message(m))
    m.wrench.force.z, m.wrench.force.x = 20.0, 1.0
    with pytest.raises(ValueError, match='lateral'):
        wire.wrench_cmd_from_bytes(serialize_message(m))
    with pytest.raises(ValueError, match='expected 2 efforts'):
        wire.effort_cmd_from_bytes(serialize_message(JointState(effort=[1.0])))
    with pytest.raises(ValueError, match='joint names'):
        wire.effort_cmd_from_bytes(serialize_message(JointState(name=['a', 'b'],
                                                                effort=[1.0, 2.0])))
    with pytest.raises(ValueError, match='2 positions'):
        wire.joints_from_bytes(serialize_message(JointState(position=[1.0])))
    # a sequence length pointing past the end is refused, not read out of bounds
    data = bytearray(w.joints(wire.Joints((1.0, 2.0), (3.0, 4.0), (0.0, 0.0)), 0))
    effort_at = w._joints._slots[-1][1]  # the effort values; their count is just before
    count_at = next(o for o in (effort_at - 4, effort_at - 8)
                    if data[o:o + 4] == (2).to_bytes(4, 'little'))
    data[count_at:count_at + 4] = (10**6).to_bytes(4, 'little')
    with pytest.raises(ValueError, match='exceeds'):
        wire.joints_from_bytes(bytes(data))


def test_stamps_off_the_grid_before_zero_or_unreadable():
    from uam_runtime import ticks

    w = wire.Wire()
    per = 2_000_000
    assert ticks.tick_of_bytes(w.clock(6_000_000), per) == 3
    assert ticks.tick_of_bytes(w.clock(5_000_000), per) is None  # between ticks
    neg = bytearray(w.clock(0))
    neg[4:12] = (-1).to_bytes(4, 'little', signed=True) + (10**9 - per).to_bytes(4, 'little')
    assert ticks.tick_of_bytes(bytes(neg), per) is None  # t = -2 ms is no tick
    for bad in (b'', b'\x00\x01\x00\x00\x01', b'\x00\x00\x00\x00' + bytes(8)):
        with pytest.raises(ValueError):
            ticks.tick_of_bytes(bad, per)


def test_one_measurement_a_tick_is_what_decode_state_gives_each_node(tick):
    """Each node's Measurement from wire.measurement equals decode_state of its own inputs.

    wire.measurement decodes a tick's odometry once for the nodes of a process; what each
    node gets equals decode_state of its own inputs (the quadrotor controller's joints NaN).
    """
    from uam_core.signals import decode_state
    from uam_runtime.interfaces import NO_JOINTS

    odom, joints = tick['odom'], tick['joints']
    for t, (first, then) in ((0.05, (joints, NO_JOINTS)), (0.07, (NO_JOINTS, joints))):
        got = [wire.measurement(t, odom, j) for j in (first, then, first)]
        assert got[2] is got[0]  # the tick's first inputs again: the same object
        for j, m in zip((first, then), got):
            want = decode_state(t, odom, j)
            for field in ('t', 'position', 'velocity', 'euler', 'euler_rate', 'q', 'dq'):
                assert np.array_equal(getattr(m, field), getattr(want, field),
                                      equal_nan=True), field
    assert wire.measurement(0.06, odom, joints).t == 0.06  # another tick: decoded anew


def test_diagnostic_array_strings_of_every_length_are_aligned_as_cdr_requires():
    """A DiagnosticArray with strings of every length mod 4 is aligned as CDR requires.

    Each sequence count after a string is aligned to 4 from the encapsulation header
    (padding 0 to 3 bytes): the bytes equal rosbags' serialization and rclpy reads back
    every field.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    words = ('', 'a', 'ab', 'abc', 'abcd')
    tree = {'header': {'stamp': {'sec': 12, 'nanosec': 345_678_901}, 'frame_id': 'frame'},
            'status': [{'level': level, 'name': 'node/' + words[i % 5],
                        'message': words[(i + 1) % 5], 'hardware_id': words[i % 5],
                        'values': [{'key': words[(i + k) % 5], 'value': words[(i + 2 * k) % 5]}
                                   for k in range(i % 3)]}
                       for i, level in enumerate((0, 1, 2, 3, 0, 1, 2, 3, 0, 1))]}
    data = wire.diagnostics_bytes(tree)
    assert data == _rosbags_bytes(topics.TOPICS['/uam/diagnostics'], tree)
    want = DiagnosticArray()
    want.header.frame_id = 'frame'
    want.header.stamp.sec, want.header.stamp.nanosec = 12, 345_678_901
    want.status = [DiagnosticStatus(level=bytes((s['level'],)), name=s['name'],
                                    message=s['message'], hardware_id=s['hardware_id'],
                                    values=[KeyValue(**kv) for kv in s['values']])
                   for s in tree['status']]
    assert deserialize_message(data, DiagnosticArray) == want


@pytest.mark.parametrize('sizes', [((2, 2, 2, 0), (2, 0, 0, 0)), ((2, 2, 2, 0), (2, 2, 2, 0))],
                         ids=['4 slots', '6 slots'])
def test_template_of_many_slots_writes_each_block_where_rclpy_reads_it(sizes):
    """A template with more than three slots writes one block per slot, in order.

    A JointTrajectory with two points (four or six float64 slots) from the template
    builder: the bytes equal rosbags' serialization, rclpy reads the stamp and every block
    where encode put it, the template's reader gives the blocks back, and a missing block
    raises ValueError.
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    o = cdr._Out()
    o.header('world_frame')
    o.strings(['q1', 'q2'])
    o.u32(len(sizes))  # points
    for point in sizes:
        for n in point:  # positions, velocities, accelerations, effort
            o.seq_doubles(n)
        o.stamp()  # time_from_start
    t = cdr.Template(o)
    values = iter(0.5 + 1.25 * k for k in range(100))
    points = [[tuple(next(values) for _ in range(n)) for n in point] for point in sizes]
    blocks = [b for point in points for b in point if b]
    ns = 7_000_000_123
    data = t.encode(ns, *blocks)
    fields = ('positions', 'velocities', 'accelerations', 'effort')
    tree = {'header': {'stamp': {'sec': 7, 'nanosec': 123}, 'frame_id': 'world_frame'},
            'joint_names': ['q1', 'q2'],
            'points': [{**{f: list(b) for f, b in zip(fields, point)},
                        'time_from_start': {'sec': 0, 'nanosec': 0}} for point in points]}
    assert data == _rosbags_bytes('trajectory_msgs/msg/JointTrajectory', tree)
    want = JointTrajectory(joint_names=['q1', 'q2'], points=[
        JointTrajectoryPoint(**dict(zip(fields, point))) for point in points])
    want.header.frame_id = 'world_frame'
    want.header.stamp.sec, want.header.stamp.nanosec = 7, 123
    assert deserialize_message(data, JointTrajectory) == want
    assert t.match(data) == (ns, blocks)
    with pytest.raises(ValueError, match=f'{len(blocks) - 1} value blocks for {len(blocks)} '
                                         'slots'):
        t.encode(ns, *blocks[:-1])


def test_measurement_of_a_new_joint_velocity_is_decoded_anew():
    """A joint state sharing only its position object with the last one gets its own dq.

    wire.measurement reuses the tick's Measurement only if both the positions and the
    velocities are the objects it was decoded from; otherwise it is decode_state's.
    """
    from uam_core.signals import decode_state

    odom = wire.Odometry((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), (0.1, 0.0, 0.0),
                         (0.0, 0.0, 0.2))
    q = (0.3, -0.4)
    first = wire.Joints(q, (1.0, 2.0), (0.0, 0.0))
    second = wire.Joints(q, (5.0, 6.0), (0.0, 0.0))
    wire.measurement(0.123, odom, first)
    m = wire.measurement(0.123, odom, second)
    want = decode_state(0.123, odom, second)
    assert tuple(m.dq) == tuple(want.dq) == (5.0, 6.0)
    assert tuple(m.q) == tuple(want.q)
