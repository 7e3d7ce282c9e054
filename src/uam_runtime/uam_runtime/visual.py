"""TF and the robot description as CDR bytes: tf2_msgs/TFMessage and std_msgs/String.

tf2_msgs is not among the rclpy wheels (docs/design.md section 11), so there is no message class
to serialize and no publisher to create: the bytes are laid out here with the project's CDR
writer (uam_runtime.cdr) and checked against rosbags' serialization (tests/test_tf.py).
They reach bags (batch mode; the graph's record stream when composed) and the live view.

    TFMessage: uint32 n, then n x TransformStamped:
        header (int32 sec, uint32 nanosec, string frame_id), string child_frame_id,
        translation (3 x float64), rotation (4 x float64, x y z w)
"""

from __future__ import annotations

import struct
from typing import Sequence

from . import cdr

TOPIC_TF = '/tf'
TOPIC_TF_STATIC = '/tf_static'
TOPIC_ROBOT_DESCRIPTION = '/robot_description'
TOPIC_DESIRED_PATH = '/uam/desired_path'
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


class TfTemplate:
    """A TFMessage of fixed frames whose stamps and transforms change each time.

    Parameters: frames, the (parent, child) frame ids of its transforms, in order.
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
        """The message at time `ns` [ns] with one 7-float block (translation xyz [m],
        rotation quaternion xyzw) per frame. Raises ValueError for a wrong number of blocks."""
        if len(transforms) != len(self._slots):
            raise ValueError(f'{len(transforms)} transforms for {len(self._slots)} frames')
        b = self._buf
        sec, nsec = divmod(int(ns), 1_000_000_000)
        for stamp, slot, values in zip(self._stamps, self._slots, transforms):
            _STAMP.pack_into(b, stamp, sec, nsec)
            _SEVEN.pack_into(b, slot, *values)
        return bytes(b)


def tf_message(ns: int, transforms) -> bytes:
    """A TFMessage of `transforms` (uam_core.tf_frames.Transform records) stamped `ns`."""
    t = TfTemplate([(x.parent, x.child) for x in transforms])
    return t.encode(ns, [(*x.translation, *x.rotation) for x in transforms])


def string_message(text: str) -> bytes:
    """std_msgs/String holding `text` (UTF-8)."""
    out = cdr._Out()
    out.string(text)
    return bytes(out.buf)
