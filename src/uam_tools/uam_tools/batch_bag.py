"""Record a batch run to MCAP with the graph's topics and types (`uam batch --record`).

The messages are the bytes the nodes publish (uam_runtime.wire, equal to rosbags'
serialization of the topics.py field descriptions: tests/test_cdr.py), so analysis reads a
batch bag and a graph bag alike. Log times are sim time, as in the graph recorder. Like the
CLIK node, the bag has /uam/desired_path, a visualization_msgs/Marker line strip through
the next 10 s of the helix, every PATH_PERIOD (uam_runtime.visual).

With ``visual=True`` the bag also holds what a 3D viewer (Foxglove, RViz) needs to show the
vehicle: /robot_description (the URDF of uam_core.urdf, std_msgs/String) and /tf_static
(rotors, end effector), both once at t = 0 and transient local, as robot_state_publisher
offers them, and /tf (world -> base_link -> link1 -> link2, and world ->
end_effector_desired, kappa_d) at every control tick (uam_core.tf_frames, bytes by
uam_tools.tf_wire). Off by default (`--visual`): 7.5% more bytes in a bag (5.37 against
4.99 MB for 5 s of the nominal helix, 2026-12-17), which the analysis does not read.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from uam_runtime import topics
from uam_runtime.visual import PATH_AHEAD, PATH_PERIOD, MarkerTemplate, PathAhead
from uam_runtime.wire import Wire, diagnostics_bytes

from uam_core.signals import quat_from_euler
from uam_core.tf_frames import WORLD

from . import tf_wire
from .bag import BagWriter


def git_revision(root: Path | None = None) -> str:
    """Return the checkout's revision (of the sources, wherever the command is run from).

    :param root: the checkout (default: the one these sources are in).
    :return: the commit's hash; 'unknown' without git.
    """
    try:
        out = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                             cwd=root or Path(__file__).resolve().parent, timeout=5)
        return out.stdout.strip() or 'unknown'
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def run_metadata(p: dict, source: str) -> dict:
    """Return what a bag stores about its run: scenario, controller, parameters, revision.

    :param p: the run's parameters.
    :param source: 'batch' or 'graph'.
    :return: the ``uam_run`` metadata record ({name: text}; the parameters as JSON).
    """
    return {'scenario': p['scenario.name'], 'controller': p['control.law'],
            'plant': p['scenario.plant'], 'source': source, 'git_revision': git_revision(),
            'parameters': json.dumps(p, sort_keys=True)}


class BatchRecorder:
    """A Simulation listener writing every topic at every tick."""

    def __init__(self, path, p: dict, overwrite: bool = False, visual: bool = False):
        self.writer = BagWriter(path, overwrite=overwrite,
                                metadata={'uam_run': run_metadata(p, 'batch')})
        for topic, msgtype in topics.TOPICS.items():
            self.writer.add_topic(topic, msgtype)
        self.period_ns = int(round(1e9 / p['rates.control']))
        self.k = 0
        self.wire = Wire()
        self.marker = MarkerTemplate(len(PATH_AHEAD))
        self.path_ahead = PathAhead()
        self.path_every = max(1, int(round(PATH_PERIOD * p['rates.control'])))
        self.tf = None
        if visual:
            self._add_visual(p)

    def _add_visual(self, p: dict) -> None:
        from uam_core.physical import PhysicalParams
        from uam_core.tf_frames import TfTree
        from uam_core.urdf import robot_description
        phys = PhysicalParams.from_params(p)
        for topic, (msgtype, qos) in tf_wire.VISUAL_TOPICS.items():
            if topic not in topics.TOPICS:  # (the desired path is always there)
                self.writer.add_topic(topic, msgtype, qos)
        self.tree = TfTree(phys)
        self.tf = tf_wire.TfTemplate(self.tree.moving_frames
                                     + ((WORLD, tf_wire.DESIRED_FRAME),))
        self.writer.write(tf_wire.TOPIC_ROBOT_DESCRIPTION,
                          tf_wire.string_message(robot_description(phys)), 0, 0)
        self.writer.write(tf_wire.TOPIC_TF_STATIC, tf_wire.tf_message(0, self.tree.static), 0, 0)

    def __call__(self, sim, t, odom, joints, ref, wrench, effort) -> None:
        """Write the messages of one tick, as the topics of the node graph carry them."""
        ns = self.k * self.period_ns
        self.k += 1
        pl = sim.plant
        p_ee, R_ee = sim.trace.last('ee_pos'), sim.trace.last('ee_rot')  # this tick's
        m, write = self.wire, self.writer.write
        base, arm = m.refs(ref, ns)
        for topic, data in (('/clock', m.clock(ns)), ('/uam/odom', m.odom(odom, ns)),
                            ('/uam/joint_states', m.joints(joints, ns)),
                            ('/uam/ee_pose', m.pose_matrix(p_ee, R_ee, ns)),
                            ('/uam/rotor_speeds', m.rotor_speeds(pl.speeds, ns)),
                            ('/uam/disturbance', m.world_force(pl.force_world, ns)),
                            ('/uam/ee_desired', m.pose_euler(ref.kappa_d, ns)),
                            ('/uam/reference/base', base), ('/uam/reference/arm', arm),
                            ('/uam/cmd/wrench', m.wrench_cmd(wrench, ns)),
                            ('/uam/cmd/arm_effort', m.effort_cmd(effort, ns))):
            write(topic, data, ns, ns)
        for node, block in (('quad_controller', sim.quad), ('arm_controller', sim.arm)):
            write('/uam/diagnostics', diagnostics_bytes(
                topics.diagnostics_msg(ns, node, block.diagnostics())), ns, ns)
        if self.tf is not None:
            k = ref.kappa_d
            desired = (k[0], k[1], k[2], *quat_from_euler(k[3], k[4], k[5]))
            write(tf_wire.TOPIC_TF, self.tf.encode(ns, self.tree.moving(
                odom.position, odom.orientation, joints.position) + [desired]), ns, ns)
        if (self.k - 1) % self.path_every == 0:  # as the CLIK node (t = k Tc)
            write(tf_wire.TOPIC_DESIRED_PATH, self.marker.encode(
                ns, self.path_ahead(sim.clik.helix, t)), ns, ns)

    def close(self, problems: list[str] | None = None) -> None:
        """Close the bag (its summary and metadata written).

        :param problems: what kept the run from finishing (a signal, an error), one line
            each; none: it ran to its end. Written as the ``uam_run_status`` metadata of
            graph bags, so that `uam bag check` and `uam analyze` say a stopped run is
            incomplete.
        """
        self.writer.add_metadata('uam_run_status', {
            'complete': 'false' if problems else 'true',
            'problems': json.dumps(list(problems or ()))})
        self.writer.close()


def record_batch(sim, path, overwrite: bool = False, visual: bool = False) -> BatchRecorder:
    """Record a batch run to an MCAP file from its next tick.

    Close the recorder after the run.

    :param sim: the run (uam_core.schedule.Simulation), not yet run.
    :param path: the bag to write.
    :param overwrite: replace an existing file.
    :param visual: also /tf, /tf_static and /robot_description (see the module).
    :return: the recorder, a listener of ``sim``.
    :raises uam_tools.bag.BagError: for a path that cannot be written (or exists, unless
        ``overwrite``).
    """
    rec = BatchRecorder(path, sim.p, overwrite, visual)
    sim.listeners.append(rec)
    return rec
