"""Quadrotor controller node: outer PID on x, y and inner STWCA or PID on z, roll, pitch, yaw.

Thin wrapper over ``uam_core.control.quad.QuadController``. Sim time, a timer at
rates.control; tick k is computed once the clock reached t_k and its inputs stamped t_k are
in (pending until then; no callback blocks):

* subscribes  /uam/odom (nav_msgs/Odometry), /uam/reference/base
  (trajectory_msgs/MultiDOFJointTrajectory) - not the joint state or the arm reference;
* publishes   /uam/cmd/wrench (geometry_msgs/WrenchStamped, body frame: force.z = U1,
  torque = U2..U4) stamped t_k, and /uam/diagnostics (sigma, K1, K2 of each inner loop).

Inputs and outputs travel as serialized messages (uam_runtime.wire); the tick logic is
uam_runtime.controller.ControllerNode.
"""

from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from uam_core.control.quad import QuadController
from uam_runtime.controller import ControllerNode
from uam_runtime.interfaces import QOS, QOS_PUB, QUAD
from uam_runtime.process import main as run_node
from uam_runtime.topics import TOPIC_CMD_WRENCH, TOPIC_ODOM, TOPIC_REF_BASE


class QuadControllerNode(ControllerNode):
    """The node of the quadrotor controller: U1..U4 of t_k (a ControllerNode).

    Its ``__init__`` names its inputs, command and their QoS; the tick callback is
    ``ControllerNode._compute`` (decode, ``QuadController.step``, encode, publish).
    """

    node_name = QUAD

    def __init__(self):
        super().__init__(
            QUAD,
            # tick k: the state and the base reference stamped t_k (no joint state or arm
            # reference: its block uses neither, and every reader costs its publisher)
            inputs=(('odom', TOPIC_ODOM, Odometry),
                    ('base', TOPIC_REF_BASE, MultiDOFJointTrajectory)),
            input_qos=QOS,
            command=(WrenchStamped, TOPIC_CMD_WRENCH), command_qos=QOS_PUB,
            tick=self._compute)

    def make_core(self, p, tc):
        """Return the uam_core QuadController of parameters `p` and period `tc` [s]."""
        return QuadController(p, tc)

    def encode_command(self, U, ns: int) -> bytes:
        """Return the WrenchStamped of U1..U4 [N, N m] stamped `ns` [ns]."""
        return self.wire.wrench_cmd(U, ns)

    def loops(self):
        """Return the InnerLoop objects (z, roll, pitch, yaw): the K1, K2 trace reads them."""
        return list(self.core.inner.values())  # z, roll, pitch, yaw


def main(args=None) -> int:
    """Entry point of ``quad_controller`` (``ros2 run uam_control_node quad_controller``).

    :param args: command-line arguments (None: sys.argv).
    :return: the exit code (uam_runtime.process.main).
    """
    return run_node(QuadControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
