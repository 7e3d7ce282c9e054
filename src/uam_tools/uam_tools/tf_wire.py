"""TF, the robot description and the desired path as CDR bytes.

The messages: tf2_msgs/TFMessage, std_msgs/String (uam_runtime.visual, which the nodes use
too) and visualization_msgs/Marker.

tf2_msgs is not among the rclpy wheels (scripts/build_tf2_msgs.py builds it at set-up where a
compiler is there: docs/design.md section 11), and the writers do not need its class: the
bytes are laid out here with the project's CDR writer (uam_runtime.cdr:
XCDR1 little endian, alignment from the end of the encapsulation header) and checked
against rosbags' serialization of the same messages (tests/test_tf.py). The MCAP schema is
the ros2msg text of tf2_msgs/msg/TFMessage with its dependencies, which the bag writer
takes from rosbags' Jazzy typestore.

    TFMessage: uint32 n, then n x TransformStamped:
        header (int32 sec, uint32 nanosec, string frame_id), string child_frame_id,
        translation (3 x float64), rotation (4 x float64, x y z w)
"""

from __future__ import annotations

from uam_runtime.visual import (DESIRED_FRAME, LATCHED_QOS, MARKER_TYPE,  # noqa: F401
                                STRING_TYPE, TF_QOS, TF_TYPE, TOPIC_DESIRED_PATH,
                                TOPIC_ROBOT_DESCRIPTION, TOPIC_TF, TOPIC_TF_STATIC,
                                VISUAL_TOPICS, TfTemplate, string_message, tf_message)


def path_marker(ns: int, points, frame: str = 'world', width: float = 0.01,
                rgba=(0.12, 0.47, 0.71, 1.0)) -> bytes:
    """Return a visualization_msgs/Marker LINE_STRIP through `points`, serialized.

    Id 0 of namespace 'uam' (each one replaces the last), serialized by rosbags
    (visualization_msgs is an ordinary type).

    :param ns: the stamp [ns].
    :param points: N x 3 [m] in ``frame``.
    :param frame: the frame id.
    :param width: the line's width [m].
    :param rgba: its colour.
    :return: the CDR bytes.
    """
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
