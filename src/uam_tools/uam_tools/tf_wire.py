"""TF, the robot description and the desired path as CDR bytes: tf2_msgs/TFMessage,
std_msgs/String and visualization_msgs/Marker.

tf2_msgs is not among the rclpy wheels (DESIGN.md section 11), so there is no message class
to serialize: the bytes are laid out here with the project's CDR writer (uam_runtime.cdr:
XCDR1 little endian, alignment from the end of the encapsulation header) and checked
against rosbags' serialization of the same messages (tests/test_tf.py). The MCAP schema is
the ros2msg text of tf2_msgs/msg/TFMessage with its dependencies, which the bag writer
takes from rosbags' Jazzy typestore.

    TFMessage: uint32 n, then n x TransformStamped:
        header (int32 sec, uint32 nanosec, string frame_id), string child_frame_id,
        translation (3 x float64), rotation (4 x float64, x y z w)
"""

from __future__ import annotations

import struct
from typing import Sequence

from uam_runtime import cdr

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


def path_marker(ns: int, points, frame: str = 'world', width: float = 0.01,
                rgba=(0.12, 0.47, 0.71, 1.0)) -> bytes:
    """visualization_msgs/Marker LINE_STRIP through `points` (N x 3 [m] in `frame`), id 0
    of namespace 'uam' (each one replaces the last), line `width` [m], colour `rgba`,
    stamped `ns`; serialized by rosbags (visualization_msgs is an ordinary type)."""
    import numpy as np
    from .bag import typestore
    ts = typestore()
    T = ts.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
    P, V = T['geometry_msgs/msg/Point'], T['geometry_msgs/msg/Vector3']
    sec, nsec = divmod(int(ns), 1_000_000_000)
    header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame)
    empty = np.zeros(0, dtype=np.uint8)
    M = T[MARKER_TYPE]
    msg = M(header=header, ns='uam', id=0, type=M.LINE_STRIP, action=M.ADD,
            pose=T['geometry_msgs/msg/Pose'](position=P(0.0, 0.0, 0.0),
                                             orientation=T['geometry_msgs/msg/Quaternion'](
                                                 0.0, 0.0, 0.0, 1.0)),
            scale=V(width, 0.0, 0.0), color=T['std_msgs/msg/ColorRGBA'](*rgba),
            lifetime=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),
            frame_locked=False, points=[P(*map(float, p)) for p in points], colors=[],
            texture_resource='', texture=T['sensor_msgs/msg/CompressedImage'](
                header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''), format='',
                data=empty),
            uv_coordinates=[], text='', mesh_resource='',
            mesh_file=T['visualization_msgs/msg/MeshFile'](filename='', data=empty),
            mesh_use_embedded_materials=False)
    return bytes(ts.serialize_cdr(msg, MARKER_TYPE))
