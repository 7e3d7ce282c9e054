"""Arm controller node: computed torque (eq. 34) with STWCA or PID in the outer loop.

Thin wrapper over ``uam_core.control.computed_torque.ComputedTorque``. Sim time, a timer at
rates.control; tick k is computed once the clock reached t_k and its inputs stamped t_k are
in (pending until then; no callback blocks):

* subscribes  /uam/odom (nav_msgs/Odometry), /uam/joint_states (sensor_msgs/JointState),
  /uam/reference/arm (trajectory_msgs/JointTrajectory) - not the base reference;
* publishes   /uam/cmd/arm_effort (sensor_msgs/JointState, effort of q1, q2) stamped t_k,
  and /uam/diagnostics (sigma, K1, K2 of each joint loop).

Inputs and outputs travel as serialized messages (uam_runtime.wire); the tick logic is
uam_runtime.controller.ControllerNode.
"""

from __future__ import annotations

from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from uam_core.control.computed_torque import ComputedTorque
from uam_runtime.controller import ControllerNode
from uam_runtime.interfaces import ARM, QOS, QOS_PUB
from uam_runtime.process import main as run_node
from uam_runtime.topics import TOPIC_CMD_EFFORT, TOPIC_JOINTS, TOPIC_ODOM, TOPIC_REF_ARM


class ArmControllerNode(ControllerNode):
    """The node of the arm controller: the joint torques of t_k (a ControllerNode).

    Its ``__init__`` names its inputs, command and their QoS; the tick callback is
    ``ControllerNode._compute`` (decode, ``ComputedTorque.step``, encode, publish).
    """

    node_name = ARM

    def __init__(self):
        super().__init__(
            ARM,
            # tick k: the state, the joint state and the arm reference stamped t_k (no base
            # reference: eq. 34 does not use it)
            inputs=(('odom', TOPIC_ODOM, Odometry), ('joints', TOPIC_JOINTS, JointState),
                    ('arm', TOPIC_REF_ARM, JointTrajectory)),
            input_qos=QOS,
            command=(JointState, TOPIC_CMD_EFFORT), command_qos=QOS_PUB,
            tick=self._compute)

    def make_core(self, p, tc):
        """Return the uam_core ComputedTorque of parameters `p` and period `tc` [s]."""
        return ComputedTorque(p, tc)

    def encode_command(self, tau, ns: int) -> bytes:
        """Return the JointState of the joint torques [N m] stamped `ns` [ns]."""
        return self.wire.effort_cmd(tau, ns)

    def loops(self):
        """Return the InnerLoop objects (q1, q2): the K1, K2 trace reads them."""
        return list(self.core.loops)  # q1, q2


def main(args=None) -> int:
    """Entry point of ``arm_controller`` (``ros2 run uam_control_node arm_controller``).

    :param args: command-line arguments (None: sys.argv).
    :return: the exit code (uam_runtime.process.main).
    """
    return run_node(ArmControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
