"""Tests of the record stream and the readers' fast path (cdr.Template.match).

The record stream (uam_runtime.record_stream) and the readers' fast path (cdr.Template.match):
what a composed process hands the recorder, and how the nodes read the graph's own layouts.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from uam_core.signals import Joints, Odometry, References
from uam_runtime import cdr, wire
from uam_runtime.record_stream import (BATCH_BYTES, STREAM_TOPICS, Batcher, StreamError,
                                       unpack)
from uam_runtime.topics import TOPIC_CLOCK, TOPIC_ODOM, TOPICS


def test_batches_carry_every_message_in_order_and_flush_at_their_size():
    sent = []
    batcher = Batcher(sent.append, batch_bytes=1000, max_bytes=3000)
    rng = random.Random(3)
    messages = [(rng.randrange(len(STREAM_TOPICS)), bytes(rng.randrange(256)
                                                          for _ in range(rng.randrange(200))))
                for _ in range(120)]
    for index, data in messages[:60]:  # no tick ends: a batch goes out at max_bytes
        batcher.add(index, data)
    assert len(sent) >= 1 and all(3000 <= len(b) < 3000 + 16 + 206 for b in sent)
    held = len(sent)
    for index, data in messages[60:]:  # a tick's end after each message: at batch_bytes
        batcher.add(index, data)
        before = len(sent)
        batcher.flush_full()
        assert len(sent) == before or 1000 <= len(sent[-1]) < 1000 + 16 + 206
    assert len(sent) - held >= 2
    batcher.flush()
    batcher.flush()  # nothing left: nothing sent
    got = [(STREAM_TOPICS.index(topic), bytes(data)) for b in sent for topic, data in unpack(b)]
    assert got == messages
    # the batch is a std_msgs/UInt8MultiArray: encapsulation, no dims, data_offset, length
    assert sent[0][:4] == b'\x00\x01\x00\x00' and sent[0][4:8] == b'\x00\x00\x00\x00'
    assert STREAM_TOPICS[:len(TOPICS)] == tuple(TOPICS) and BATCH_BYTES > 0
    assert STREAM_TOPICS[len(TOPICS):] == ('/tf', '/tf_static', '/robot_description')


def test_a_batch_decodes_with_rclpy_as_uint8multiarray():
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import UInt8MultiArray
    sent = []
    batcher = Batcher(sent.append)
    batcher.add(STREAM_TOPICS.index(TOPIC_ODOM), b'\x00\x01\x00\x00abc')
    batcher.flush()
    msg = deserialize_message(sent[0], UInt8MultiArray)
    assert list(msg.layout.dim) == [] and len(msg.data) == 6 + 7


@pytest.mark.parametrize('cut', ['short', 'length', 'index', 'frame'])
def test_malformed_batches_are_refused(cut):
    sent = []
    batcher = Batcher(sent.append)
    batcher.add(STREAM_TOPICS.index(TOPIC_CLOCK), b'\x00\x01\x00\x00' + bytes(8))
    batcher.flush()
    data = bytearray(sent[0])
    if cut == 'short':
        data = data[:10]
    elif cut == 'length':
        data[12] += 1  # the array claims more than there is
    elif cut == 'index':
        data[16] = 200  # no such topic
    else:
        data = data[:-1]
        data[12] -= 1  # the frame's bytes run past the batch
    with pytest.raises(StreamError):
        list(unpack(bytes(data)))


def _values(rng, n):
    return tuple(rng.uniform(-10, 10) for _ in range(n))


def test_fast_path_reads_what_the_general_readers_read():
    rng = random.Random(5)
    w = wire.Wire()
    for _ in range(20):
        ns = rng.randrange(0, 10**12)
        odom = Odometry(_values(rng, 3), _values(rng, 4), _values(rng, 3), _values(rng, 3))
        data = w.odom(odom, ns)
        assert wire._LAYOUT._odom.match(data) is not None
        gns, pose, twist = cdr.read_odometry(data)
        got_ns, got = wire.odom_from_bytes(data)
        assert got_ns == gns == ns
        assert (tuple(got.position), tuple(got.orientation)) == (pose[:3], pose[3:])
        assert (tuple(got.linear), tuple(got.angular)) == (twist[:3], twist[3:])

        joints = Joints(_values(rng, 2), _values(rng, 2), _values(rng, 2))
        data = w.joints(joints, ns)
        _, _, pos, vel, eff = cdr.read_joint_state(data)
        _, got = wire.joints_from_bytes(data)
        assert (tuple(got.position), tuple(got.velocity), tuple(got.effort)) == (pos, vel, eff)

        z, dz, ddz = (np.array(_values(rng, 6)) for _ in range(3))
        base, arm = w.refs(References(0.0, z, dz, ddz, np.zeros(6)), ns)
        ref = wire.refs_from_bytes(1.0, base, arm)
        _, tr, v, a = cdr.read_multi_dof_trajectory(base)
        _, _, qa, dqa, ddqa = cdr.read_joint_trajectory(arm)
        assert tuple(ref.zeta[:3]) == tr[:3] and tuple(ref.zeta[4:]) == qa
        assert tuple(ref.zeta_dot) == (*v[:3], v[5], *dqa)
        assert tuple(ref.zeta_ddot) == (*a[:3], a[5], *ddqa)

        U = _values(rng, 4)
        data = w.wrench_cmd(U, ns)
        assert tuple(wire.wrench_cmd_from_bytes(data)) == U
        tau = _values(rng, 2)
        assert tuple(wire.effort_cmd_from_bytes(w.effort_cmd(tau, ns))) == tau


def test_other_layouts_take_the_general_reader():
    # another frame name, a covariance, three joints: not the graph's layout, still read
    w = wire.Wire()
    other = cdr.odometry('map', 'base_link').encode(7, (1, 2, 3, 0, 0, 0, 1), (4, 5, 6, 7, 8, 9))
    assert wire._LAYOUT._odom.match(other) is None
    ns, odom = wire.odom_from_bytes(other)
    assert ns == 7 and tuple(odom.position) == (1, 2, 3) and tuple(odom.angular) == (7, 8, 9)
    data = bytearray(w.odom(Odometry((1, 2, 3), (0, 0, 0, 1), (0, 0, 0), (0, 0, 0)), 9))
    data[200] = 1  # a byte of the pose covariance
    assert wire._LAYOUT._odom.match(bytes(data)) is None
    assert tuple(wire.odom_from_bytes(bytes(data))[1].position) == (1, 2, 3)
    three = cdr.joint_state(['q1', 'q2', 'q3'], '', effort=3).encode(0, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError):
        wire.effort_cmd_from_bytes(three)
    renamed = cdr.joint_state(['a', 'b'], '', effort=2).encode(0, (1.0, 2.0))
    with pytest.raises(ValueError):
        wire.effort_cmd_from_bytes(renamed)  # the names are still checked
    nan = w.wrench_cmd((math.nan, 0.0, 0.0, 0.0), 0)
    with pytest.raises(ValueError):
        wire.wrench_cmd_from_bytes(nan)  # and the values
