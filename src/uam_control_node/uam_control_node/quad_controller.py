"""Quadrotor controller node: outer PID on x, y and inner STWCA or PID on z, roll, pitch, yaw.

Thin wrapper over ``uam_core.control.quad.QuadController``. Sim time, a timer at
rates.control; tick k is computed once the clock reached t_k and /uam/odom and
/uam/reference/base stamped t_k are in (pending until then; no callback blocks; the joint
state and the arm reference are not its inputs). Inputs and outputs travel as serialized
messages (uam_tools.wire). Publishes /uam/cmd/wrench (geometry_msgs/WrenchStamped, body
frame: force.z = U1, torque = U2..U4) stamped t_k, and /uam/diagnostics (sigma, K1, K2 of
each inner loop).
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter

from geometry_msgs.msg import WrenchStamped

from uam_core.control.quad import QuadController
from uam_tools import ros_io as io


class QuadControllerNode(io.ControllerBase, Node):
    node_name = io.QUAD

    def __init__(self):
        Node.__init__(self, io.QUAD, parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.pub_cmd = self.create_publisher(WrenchStamped, io.TOPIC_CMD_WRENCH, io.QOS)
        self.wire = io.wire.Wire()
        self.last_cmd = b''
        self.setup_controller(io.QUAD)

    def make_core(self, p, tc):
        return QuadController(p, tc)

    def publish_command(self, U, ns: int) -> None:
        self.last_cmd = self.wire.wrench_cmd(U, ns)
        self.pub_cmd.publish(self.last_cmd)

    def republish(self) -> None:
        self.pub_cmd.publish(self.last_cmd)

    def loops(self):
        return list(self.core.inner.values())  # z, roll, pitch, yaw


def main(args=None) -> int:
    return io.main(QuadControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
