"""Arm controller node: computed torque (eq. 34) with STWCA or PID in the outer loop.

Thin wrapper over ``uam_core.control.computed_torque.ComputedTorque``. Sim time, a timer at
rates.control; tick k is computed once the clock reached t_k and /uam/odom,
/uam/joint_states and /uam/reference/arm stamped t_k are in (pending until then; no
callback blocks; the base reference is not its input). Inputs and outputs travel as
serialized messages (uam_tools.wire). Publishes /uam/cmd/arm_effort (sensor_msgs/JointState,
effort of q1, q2) stamped t_k, and /uam/diagnostics (sigma, K1, K2 of each joint loop).
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter

from sensor_msgs.msg import JointState

from uam_core.control.computed_torque import ComputedTorque
from uam_tools import ros_io as io


class ArmControllerNode(io.ControllerBase, Node):
    node_name = io.ARM

    def __init__(self):
        Node.__init__(self, io.ARM, parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.pub_cmd = self.create_publisher(JointState, io.TOPIC_CMD_EFFORT, io.QOS)
        self.wire = io.wire.Wire()
        self.last_cmd = b''
        self.setup_controller(io.ARM)

    def make_core(self, p, tc):
        return ComputedTorque(p, tc)

    def publish_command(self, tau, ns: int) -> None:
        self.last_cmd = self.wire.effort_cmd(tau, ns)
        self.pub_cmd.publish(self.last_cmd)

    def republish(self) -> None:
        self.pub_cmd.publish(self.last_cmd)

    def loops(self):
        return list(self.core.loops)  # q1, q2


def main(args=None) -> int:
    return io.main(ArmControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
