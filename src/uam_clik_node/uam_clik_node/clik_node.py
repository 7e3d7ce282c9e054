"""CLIK node: desired end-effector trajectory and the references of eq. 21.

Thin wrapper over ``uam_core.clik.Clik``. Runs on sim time with a timer at rates.control;
tick k is computed once the clock reached t_k and /uam/odom (nav_msgs/Odometry) and
/uam/joint_states (sensor_msgs/JointState) stamped t_k, its subscriptions, are in (if the
state is late the tick is pending and computed on its arrival; no callback ever blocks).
Inputs and outputs travel as serialized messages (uam_runtime.wire). Publishes, stamped t_k:

* /uam/reference/base  trajectory_msgs/MultiDOFJointTrajectory: x y z, yaw as a quaternion,
  their rates (linear, angular.z) and accelerations;
* /uam/reference/arm   trajectory_msgs/JointTrajectory: q_r, qdot_r, qddot_r;
* /uam/ee_desired      geometry_msgs/PoseStamped: kappa_d (while someone subscribes);
* /uam/desired_path    visualization_msgs/Marker: a line strip through the desired
  end-effector positions of the next 10 s, every 0.5 s of sim time (while someone
  subscribes: the recorder does);
* /tf world -> end_effector_desired, kappa_d, every 0.01 s of sim time (100 Hz, as the
  plant's /tf; uam_runtime.visual.TF_PERIOD): composed, to the record stream (for the bag
  and the live view); on DDS while a reader is matched, where tf2_msgs imports
  (uam_runtime.visual.DdsTf).

With ``trace_file`` set it writes kappa_d and zeta_r (as published) of every tick, exact
float64, to an
.npz when it stops; `uam run` computes the tracking metrics from it.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import Marker

from uam_core.clik import Clik
from uam_core.signals import quat_from_euler
from uam_core.tf_frames import WORLD
from uam_runtime import wire
from uam_runtime.interfaces import CLIK, QOS, QOS_PUB
from uam_runtime.node import UamNode
from uam_runtime.parameters import NodeConfig
from uam_runtime.process import main as run_node
from uam_runtime.ticks import period_ns, save_timing, save_trace
from uam_runtime.topics import (TOPIC_DESIRED_PATH, TOPIC_EE_DESIRED, TOPIC_JOINTS,
                                TOPIC_ODOM, TOPIC_REF_ARM, TOPIC_REF_BASE)
from uam_runtime.visual import (DESIRED_FRAME, PATH_AHEAD, PATH_PERIOD, TF_PERIOD,
                                TOPIC_TF, DdsTf,
                                MarkerTemplate, TfTemplate, enabled as visual_enabled,
                                PathAhead)


class ClikNode(UamNode):
    """The CLIK: references of t_k from the state of t_k (eq. 21), one tick at a time.

    Its topics, QoS and tick callback (``_compute``) are named in ``__init__``.
    """

    node_name = CLIK

    def __init__(self):
        super().__init__(CLIK, use_sim_time=True)
        self.cfg = NodeConfig(self, CLIK, self._on_change)
        p = self.cfg.p
        rate = p['rates.control']
        self.tc = 1.0 / rate  # t_k = k * tc, as in the batch loop
        self.per_ns = period_ns(rate)
        self.clik = Clik(p, self.tc)
        self.pub_base = self.create_publisher(MultiDOFJointTrajectory, TOPIC_REF_BASE, QOS_PUB)
        self.pub_arm = self.create_publisher(JointTrajectory, TOPIC_REF_ARM, QOS_PUB)
        self.pub_des = self.create_publisher(PoseStamped, TOPIC_EE_DESIRED, QOS_PUB)
        self.pub_path = self.create_publisher(Marker, TOPIC_DESIRED_PATH, QOS_PUB)
        self.path_every = max(1, int(round(PATH_PERIOD * rate)))  # ticks between markers
        self.tf_every = max(1, int(round(TF_PERIOD * rate)))  # and between frames
        self.marker = MarkerTemplate(len(PATH_AHEAD))
        self.path_ahead = PathAhead()
        self.tf_desired = TfTemplate([(WORLD, DESIRED_FRAME)])
        self.dds_tf = DdsTf(self)  # its writer made at the first tick (DdsTf says why)
        self.visual = visual_enabled()  # the desired frame and path (UAM_VISUAL)
        self.wire = wire.Wire()
        self.out = (b'', b'', b'')  # base, arm, ee_desired of the last tick
        # tick k: the state stamped t_k (eq. 21 takes nothing else), computed by _compute
        self.sync = self.subscribe_ticks(
            (('odom', TOPIC_ODOM, Odometry), ('joints', TOPIC_JOINTS, JointState)), QOS,
            self.per_ns, self.tc, self._compute, self._resend, bool(p['timing_file']))
        self.bad_inputs = 0
        self.last_k = -1
        self.trace: list[tuple] | None = [] if p['trace_file'] else None

    def _on_change(self, p, keys) -> None:
        self.clik.set_params(p)  # takes effect at the next tick

    def _compute(self, k: int, msgs: dict) -> None:
        try:
            _, odom = wire.odom_from_bytes(msgs['odom'])
            _, joints = wire.joints_from_bytes(msgs['joints'])
        except ValueError as exc:
            self.bad_inputs += 1
            self.get_logger().error(f'tick {k}: malformed state: {exc}')
            return
        meas = wire.measurement(k * self.tc, odom, joints)
        ref = self.clik.step(meas)
        ns = k * self.per_ns
        base, arm = self.wire.refs(ref, ns)
        self.out = (base, arm, self.wire.pose_euler(ref.kappa_d, ns))
        self._publish()
        if self.visual:
            self._visual(k, ns, ref.kappa_d)
        self.last_k = k
        if self.trace is not None:
            # zeta_r as published and computed with (psi_r after its quaternion), as batch
            # mode records it
            self.trace.append((k, ref.kappa_d.copy(), ref.wire().zeta))

    def _publish(self) -> None:
        base, arm, desired = self.out
        self.pub_base.publish(base)
        self.pub_arm.publish(arm)
        if self.listened(self.pub_des):  # no cost when nobody listens
            self.pub_des.publish(desired)

    def _visual(self, k: int, ns: int, kappa_d) -> None:
        """Publish the desired end-effector frame and the desired path ahead.

        The frame in /tf every tf_every ticks (to the record stream, composed, and to DDS
        readers), the path every path_every ticks; only when someone takes them.
        """
        if k % self.tf_every == 0:
            stream, dds = self.record_stream, self.dds_tf
            dds.start()
            record = stream is not None and stream.active()
            live = dds.listened()
            if record or live:
                x = kappa_d
                data = self.tf_desired.encode(
                    ns, [(x[0], x[1], x[2], *quat_from_euler(x[3], x[4], x[5]))])
                if record:
                    stream.add(TOPIC_TF, data)
                if live:
                    dds.publish(data)
        if k % self.path_every == 0 and self.listened(self.pub_path):
            self.pub_path.publish(self.marker.encode(ns, self.path_ahead(self.clik.helix,
                                                                         k * self.tc)))

    def _resend(self, k: int) -> None:
        if k == self.last_k:  # the plant re-sent a tick we answered: answer again
            self._publish()

    def finish(self) -> None:
        """Write the timing and trace files the parameters ask for."""
        p = self.cfg.p
        if p['timing_file'] and self.sync.timing is not None:
            save_timing(p['timing_file'], self.sync.timing, ('k', 'ready', 'done'))
        if self.trace is not None:
            # kappa_d exactly as computed (the PoseStamped carries it as a quaternion)
            save_trace(p['trace_file'], self.trace, (('kappa_d', 6), ('zeta_r', 6)),
                       self.sync.counts(self.bad_inputs))


def main(args=None) -> int:
    """Entry point of ``clik_node`` (``ros2 run uam_clik_node clik_node``).

    :param args: command-line arguments (None: sys.argv).
    :return: the exit code (uam_runtime.process.main).
    """
    return run_node(ClikNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
