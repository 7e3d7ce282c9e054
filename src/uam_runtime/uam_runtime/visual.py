"""TF and the robot description as CDR bytes: tf2_msgs/TFMessage and std_msgs/String.

tf2_msgs is not among the rclpy wheels (docs/design.md section 11): the bytes are laid out
here with the project's CDR writer (uam_runtime.cdr) and checked against rosbags'
serialization (tests/test_tf.py) and, where scripts/build_tf2_msgs.py built tf2_msgs into the
venv, rclpy's (tests/test_tf_dds.py). They reach bags (batch mode; the graph's record stream
when composed), the live view and, when tf2_msgs imports, /tf and /tf_static on DDS
(:class:`DdsTf`: RViz, tf2_echo, Foxglove on a live graph).
The desired path (visualization_msgs/Marker, an ordinary type) is laid out here too, by
:class:`MarkerTemplate`, because rosbags' serializer takes 7 ms for one, too long for a
node's tick; its bytes equal rosbags' (tests/test_visual_graph.py).

    TFMessage: uint32 n, then n x TransformStamped:
        header (int32 sec, uint32 nanosec, string frame_id), string child_frame_id,
        translation (3 x float64), rotation (4 x float64, x y z w)
"""

from __future__ import annotations

import os
import struct
from typing import Sequence

from . import cdr
from .topics import TOPIC_DESIRED_PATH

TOPIC_TF = '/tf'
TOPIC_TF_STATIC = '/tf_static'
TOPIC_ROBOT_DESCRIPTION = '/robot_description'
MARKER_TYPE = 'visualization_msgs/msg/Marker'
DESIRED_FRAME = 'end_effector_desired'  # kappa_d, in /tf under world
TF_TYPE = 'tf2_msgs/msg/TFMessage'
STRING_TYPE = 'std_msgs/msg/String'
# What robot_state_publisher offers: /tf_static and /robot_description transient local,
# depth 1, so that a late subscriber (a viewer opened later) still gets them.
LATCHED_QOS = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
               'durability': 'transient_local'}
TF_QOS = {'history': 'keep_last', 'depth': 100, 'reliability': 'reliable',
          'durability': 'volatile'}
VISUAL_TOPICS = {TOPIC_TF: (TF_TYPE, TF_QOS), TOPIC_TF_STATIC: (TF_TYPE, LATCHED_QOS),
                 TOPIC_ROBOT_DESCRIPTION: (STRING_TYPE, LATCHED_QOS),
                 TOPIC_DESIRED_PATH: (MARKER_TYPE, TF_QOS)}

_STAMP = struct.Struct('<iI')
_SEVEN = struct.Struct('<7d')
# Marker.LINE_STRIP, Marker.ADD
LINE_STRIP, ADD = 4, 0
PATH_PERIOD = 0.5  # s of sim time between two desired-path markers (2 Hz)
# s of sim time between two /tf messages of the graph's nodes (100 Hz, every 10th tick at the
# default 1 kHz: more than a viewer draws, and a tenth of the cost; /uam/odom, /uam/ee_pose,
# /uam/ee_desired have every tick). Batch bags (--visual) have /tf at every tick.
TF_PERIOD = 0.01
PATH_STEP = 0.05  # s between two points of the desired path
PATH_AHEAD = tuple(PATH_STEP * i for i in range(201))  # s: the next 10 s of the trajectory
PATH_COLOR = (0.12, 0.47, 0.71, 1.0)  # rgba, the animation's desired-path blue


class TfTemplate:
    """A TFMessage of fixed frames whose stamps and transforms change each time.

    :param frames: the (parent, child) frame ids of its transforms, in order.
    """

    def __init__(self, frames: Sequence[tuple[str, str]]):
        out = cdr._Out()
        out.u32(len(frames))
        self._stamps = []
        for parent, child in frames:
            out.align(4)
            self._stamps.append(len(out.buf))
            out.header(parent)
            out.string(child)
            out.doubles(7)  # translation then rotation: one run of float64
        self._buf = out.buf
        self._slots = [offset for offset, _ in out.slots]
        self.frames = tuple(frames)

    def encode(self, ns: int, transforms: Sequence[Sequence[float]]) -> bytes:
        """Write the message at time `ns` [ns].

        :param transforms: one 7-float block (translation xyz [m], rotation quaternion
            xyzw) per frame.
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        :raises ValueError: for a wrong number of blocks.
        """
        if len(transforms) != len(self._slots):
            raise ValueError(f'{len(transforms)} transforms for {len(self._slots)} frames')
        b = self._buf
        sec, nsec = divmod(int(ns), 1_000_000_000)
        for stamp, slot, values in zip(self._stamps, self._slots, transforms):
            _STAMP.pack_into(b, stamp, sec, nsec)
            _SEVEN.pack_into(b, slot, *values)
        return bytes(b)


def tf_message(ns: int, transforms) -> bytes:
    """A TFMessage of `transforms` (uam_core.tf_frames.Transform records) stamped `ns`.

    :param ns: the stamp [ns].
    :param transforms: uam_core.tf_frames.Transform records.
    :return: the CDR bytes.
    """
    t = TfTemplate([(x.parent, x.child) for x in transforms])
    return t.encode(ns, [(*x.translation, *x.rotation) for x in transforms])


def string_message(text: str) -> bytes:
    """std_msgs/String holding `text` (UTF-8).

    :param text: the string.
    :return: the CDR bytes.
    """
    out = cdr._Out()
    out.string(text)
    return bytes(out.buf)


class MarkerTemplate:
    """A visualization_msgs/Marker: a LINE_STRIP of a fixed number of points.

    Id 0 of namespace 'uam' (each one replaces the last), identity pose, never expiring.

    :param n_points: how many points every message has.
    :param frame: the frame the points are in (REP-105: 'world').
    :param width: the line width [m] (scale.x).
    :param rgba: the colour, four floats in 0..1.
    """

    def __init__(self, n_points: int, frame: str = 'world', width: float = 0.01,
                 rgba=PATH_COLOR):
        out = cdr._Out()
        out.header(frame)
        out.string('uam')
        for value in (0, LINE_STRIP, ADD):  # id, type, action (int32)
            out.u32(value)
        out.align(8)
        out.buf += struct.pack('<7d', 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)  # pose
        out.buf += struct.pack('<3d', width, 0.0, 0.0)  # scale
        out.align(4)
        out.buf += struct.pack('<4f', *rgba)
        out.buf += struct.pack('<iI', 0, 0)  # lifetime: forever
        out.buf += b'\x00'  # frame_locked
        out.u32(n_points)
        out.align(8)
        self._points = len(out.buf)
        out.buf += bytes(24 * n_points)
        out.u32(0)  # colors
        out.string('')  # texture_resource
        out.header('')  # texture (sensor_msgs/CompressedImage): header, format, data
        out.string('')
        out.u32(0)
        out.u32(0)  # uv_coordinates
        out.string('')  # text
        out.string('')  # mesh_resource
        out.string('')  # mesh_file.filename
        out.u32(0)  # mesh_file.data
        out.buf += b'\x00'  # mesh_use_embedded_materials
        self._buf = out.buf
        self.n_points = n_points

    def encode(self, ns: int, points) -> bytes:
        """The marker stamped `ns` [ns] through `points` (n_points x 3 [m]).

        :param ns: the stamp [ns].
        :param points: the line's points (n_points, 3) [m].
        :return: the CDR bytes.
        :raises ValueError: `points` is not n_points x 3.
        :raises ValueError: if ``points`` is not n_points x 3.
        """
        import numpy as np
        xyz = np.ascontiguousarray(points, dtype='<f8')
        if xyz.shape != (self.n_points, 3):
            raise ValueError(f'{xyz.shape} points for a marker of {self.n_points} x 3')
        b = self._buf
        _STAMP.pack_into(b, 4, *divmod(int(ns), 1_000_000_000))
        b[self._points:self._points + xyz.nbytes] = xyz.tobytes()
        return bytes(b)


class PathAhead:
    """The desired end-effector positions over the next 10 s, for the desired-path marker.

    The points lie on a grid of PATH_STEP seconds from t = 0 (point n at n PATH_STEP), so
    that consecutive markers share all but PATH_PERIOD / PATH_STEP of their points: each is
    sampled once (10 samples a marker instead of 201; a sample of the helix costs 5-50 us).
    """

    def __init__(self):
        self._trajectory = None
        self._points: dict[int, object] = {}

    def __call__(self, trajectory, t: float) -> list:
        """Return the path ahead: len(PATH_AHEAD) positions xyz [m] of `trajectory`.

        :param trajectory: a uam_core Trajectory (``sample(t)`` gives kappa_d first).
        :param t: the time [s]; the path starts at the grid point nearest it.
        :return: a list of position triples.
        """
        if trajectory is not self._trajectory:  # a new one (its parameters changed)
            self._trajectory, self._points = trajectory, {}
        first = int(round(t / PATH_STEP))
        points = self._points
        for n in [n for n in points if n < first]:
            del points[n]
        out = []
        for n in range(first, first + len(PATH_AHEAD)):
            p = points.get(n)
            if p is None:
                p = points[n] = trajectory.sample(n * PATH_STEP)[0][:3]
            out.append(p)
        return out


def tf_message_class():
    """Return tf2_msgs.msg.TFMessage, or None where tf2_msgs is not installed.

    The ROS wheels lack it; scripts/setup.sh builds it into the venv when a C/C++ compiler
    and Python.h are there (scripts/build_tf2_msgs.py). A full ROS install has it.

    :return: the message class, or None.
    """
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def _qos(spec: dict):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy[spec['history'].upper()], depth=spec['depth'],
                      reliability=ReliabilityPolicy[spec['reliability'].upper()],
                      durability=DurabilityPolicy[spec['durability'].upper()])


class DdsTf:
    """A node's /tf (and /tf_static) writers on DDS, from the CDR bytes it builds anyway.

    As tf2's broadcasters offer them: /tf reliable, volatile, depth 100; /tf_static
    reliable, transient local, depth 1 (a viewer opened later still gets it), published
    once. Inactive (every call a no-op) where tf2_msgs does not import.

    The writers are made at the node's first tick (:meth:`start`), after the process
    counted its publishers (uam_runtime.process) and a composed process routed them
    (uam_runtime.composition): TF on DDS is neither counted against the bag (the bag's TF
    comes from the record stream, composed; an isolated recorder has no TF reader) nor
    recorded twice, so bags and run status are what they were without it. /tf is published
    only while a reader is matched (asked at most every 0.1 s, like the nodes' other
    optional topics), inline: one message every TF_PERIOD of sim time.

    :param node: the rclpy node that owns the writers.
    """

    def __init__(self, node):
        self._node = node
        self.available = tf_message_class() is not None
        self._tf = None
        self.started = False
        self.listened = lambda: False  # until start()

    def start(self, static: bytes | None = None) -> None:
        """Create the writers (once); publish `static` on /tf_static if given.

        :param static: a TFMessage's CDR bytes (the fixed frames), or None for no
            /tf_static writer.
        """
        if self.started or not self.available:
            return
        self.started = True
        from .node import Cached
        msg_type = tf_message_class()
        node = self._node
        self._tf = node.create_publisher(msg_type, TOPIC_TF, _qos(TF_QOS))
        self.listened = Cached(self._tf.get_subscription_count, 0.1)
        if static is not None:
            self._static = node.create_publisher(msg_type, TOPIC_TF_STATIC, _qos(LATCHED_QOS))
            self._static.publish(static)  # kept by the writer for readers that come later

    def publish(self, data: bytes) -> None:
        """Publish a TFMessage's CDR bytes on /tf (call only when :attr:`listened`).

        :param data: the CDR bytes of a TFMessage.
        """
        self._tf.publish(data)


def enabled() -> bool:
    """Whether the nodes produce the visual topics: UAM_VISUAL '1' (the default) or '0'.

    The visual topics: /tf, /tf_static, /robot_description to the record stream and
    /uam/desired_path; off for measuring their cost (benchmarks/bench_visual.py).

    :return: True for '1' (or unset), False for '0'.
    :raises ValueError: UAM_VISUAL is set to anything else.
    """
    value = os.environ.get('UAM_VISUAL', '1')
    if value not in ('0', '1'):
        raise ValueError(f'UAM_VISUAL={value!r}: must be 0 or 1')
    return value == '1'
