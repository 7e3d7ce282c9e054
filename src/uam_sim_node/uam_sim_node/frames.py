"""The plant's frames for viewers: /robot_description on DDS, TF to the record stream.

Part of the sim node (uam_sim_node.sim_node): what 3D viewers (Foxglove, the live view) and
the bag get of the vehicle and arm, apart from the plant's tick logic. tf2_msgs has no
message class here to publish TF with, so /tf and /tf_static go to the record stream only
(a composed process's recorder writes them to the bag).
"""

from __future__ import annotations

from uam_runtime.interfaces import LATCHED_QOS
from uam_runtime.visual import (TOPIC_ROBOT_DESCRIPTION, TOPIC_TF, TOPIC_TF_STATIC, TfTemplate,
                                string_message, tf_message)


def publish_description(node, phys):
    """Publish /robot_description (std_msgs/String, the run's URDF) once; return the publisher.

    As robot_state_publisher offers it: reliable, transient local, depth 1, so that a viewer
    that subscribes later still gets it. Published before the node's publishers are counted
    (uam_runtime.process) and, composed, routed: the bag's copy comes from the record stream
    (:meth:`PlantFrames.record`), this one is for DDS readers.

    :param node: the sim node.
    :param phys: the run's uam_core.model.PhysicalParams.
    """
    from std_msgs.msg import String
    from uam_core.urdf import robot_description
    pub = node.create_publisher(String, TOPIC_ROBOT_DESCRIPTION, LATCHED_QOS)
    pub.publish(String(data=robot_description(phys)))
    return pub


class PlantFrames:
    """TF of the vehicle and arm for the record stream, its template made at first use.

    :param cfg: the node's uam_runtime.parameters.NodeConfig (its parameters as they are at
        the first recorded tick).
    """

    def __init__(self, cfg):
        self._cfg = cfg
        self._tree = None
        self._template = None

    def record(self, stream, odom, joints, ns: int) -> None:
        """Hand /tf of the tick to the record stream (the first time /tf_static too).

        The first time also the robot description.

        :param stream: the process's uam_runtime.composition.RecordStream.
        :param odom: the tick's Odometry signal; ``joints`` its Joints.
        :param ns: the stamp [ns].
        """
        if self._template is None:
            from uam_core.model import PhysicalParams
            from uam_core.tf_frames import TfTree
            from uam_core.urdf import robot_description
            phys = PhysicalParams.from_params(self._cfg.p)
            self._tree = tree = TfTree(phys)
            self._template = TfTemplate(tree.moving_frames)
            stream.add(TOPIC_ROBOT_DESCRIPTION, string_message(robot_description(phys)))
            stream.add(TOPIC_TF_STATIC, tf_message(ns, tree.static))
        stream.add(TOPIC_TF, self._template.encode(ns, self._tree.moving(
            odom.position, odom.orientation, joints.position)))
