"""The plant's frames for viewers: /robot_description, TF to the record stream and DDS.

Part of the sim node (uam_sim_node.sim_node): what 3D viewers (Foxglove, the live view,
RViz, tf2_echo) and the bag get of the vehicle and arm, apart from the plant's tick logic.
/tf and /tf_static go to the record stream (a composed process's recorder writes them to
the bag) and, where tf2_msgs imports (scripts/build_tf2_msgs.py), on DDS
(uam_runtime.visual.DdsTf): the same bytes.
"""

from __future__ import annotations

from uam_runtime.interfaces import LATCHED_QOS
from uam_runtime.visual import (TOPIC_ROBOT_DESCRIPTION, TOPIC_TF, TOPIC_TF_STATIC, DdsTf,
                                TfTemplate, string_message, tf_message)


def publish_description(node, phys):
    """Publish /robot_description (std_msgs/String, the run's URDF) once; return the publisher.

    As robot_state_publisher offers it: reliable, transient local, depth 1, so that a viewer
    that subscribes later still gets it. Published before the node's publishers are counted
    (uam_runtime.process) and, composed, routed: the bag's copy comes from the record stream
    (:meth:`PlantFrames.tick`), this one is for DDS readers.

    :param node: the sim node.
    :param phys: the run's uam_core.model.PhysicalParams.
    """
    from std_msgs.msg import String
    from uam_core.urdf import robot_description
    pub = node.create_publisher(String, TOPIC_ROBOT_DESCRIPTION, LATCHED_QOS)
    pub.publish(String(data=robot_description(phys)))
    return pub


class PlantFrames:
    """TF of the vehicle and arm for the record stream and DDS, its template made at first use.

    :param cfg: the node's uam_runtime.parameters.NodeConfig (its parameters as they are at
        the first tick that needs the frames).
    :param node: the sim node, owner of the DDS writers; None for the record stream only.
    """

    def __init__(self, cfg, node=None):
        self._cfg = cfg
        self._tree = None
        self._template = None
        self._recorded = False
        self.dds = DdsTf(node) if node is not None else None

    def _setup(self) -> None:
        if self._template is None:
            from uam_core.model import PhysicalParams
            from uam_core.tf_frames import TfTree
            self._phys = PhysicalParams.from_params(self._cfg.p)
            self._tree = TfTree(self._phys)
            self._template = TfTemplate(self._tree.moving_frames)

    def tick(self, stream, odom, joints, ns: int) -> None:
        """Hand /tf of the tick to whoever takes it: the record stream, DDS readers.

        The first time it is recorded also the robot description and /tf_static; the first
        call starts the DDS writers (/tf_static published then, stamped `ns`). Nothing is
        built when nobody takes it.

        :param stream: the process's uam_runtime.composition.RecordStream, or None
            (isolated).
        :param odom: the tick's Odometry signal; ``joints`` its Joints.
        :param ns: the stamp [ns].
        """
        dds = self.dds
        if dds is not None and dds.available and not dds.started:
            self._setup()
            dds.start(tf_message(ns, self._tree.static))
        record = stream is not None and stream.active()
        live = dds is not None and dds.listened()
        if not (record or live):
            return
        self._setup()
        data = self._template.encode(ns, self._tree.moving(
            odom.position, odom.orientation, joints.position))
        if record:
            if not self._recorded:
                from uam_core.urdf import robot_description
                stream.add(TOPIC_ROBOT_DESCRIPTION, string_message(robot_description(self._phys)))
                stream.add(TOPIC_TF_STATIC, tf_message(ns, self._tree.static))
                self._recorded = True
            stream.add(TOPIC_TF, data)
        if live:
            dds.publish(data)
