"""The graph's topics (docs/design.md section 7) and their message contents, without rclpy.

Each ``*_msg`` function returns a message as a plain nested dict of its fields, built from
uam_core signals: the documented contents of every message. uam_runtime.wire writes the same
messages as bytes for the nodes and batch mode; tests/test_cdr.py checks those bytes
against rosbags' serialization of these dicts.
"""

from __future__ import annotations

import math

from uam_core.signals import quat_from_euler, yaw_quat

TOPIC_CLOCK = '/clock'
TOPIC_ODOM = '/uam/odom'
TOPIC_JOINTS = '/uam/joint_states'
TOPIC_EE_POSE = '/uam/ee_pose'
TOPIC_EE_DESIRED = '/uam/ee_desired'
TOPIC_REF_BASE = '/uam/reference/base'
TOPIC_REF_ARM = '/uam/reference/arm'
TOPIC_CMD_WRENCH = '/uam/cmd/wrench'
TOPIC_CMD_EFFORT = '/uam/cmd/arm_effort'
TOPIC_ROTORS = '/uam/rotor_speeds'
TOPIC_DISTURBANCE = '/uam/disturbance'
TOPIC_DIAGNOSTICS = '/uam/diagnostics'
# the desired end-effector path ahead, a line strip for 3D viewers (uam_runtime.visual)
TOPIC_DESIRED_PATH = '/uam/desired_path'

# topic -> message type
TOPICS = {
    TOPIC_CLOCK: 'rosgraph_msgs/msg/Clock',
    TOPIC_ODOM: 'nav_msgs/msg/Odometry',
    TOPIC_JOINTS: 'sensor_msgs/msg/JointState',
    TOPIC_EE_POSE: 'geometry_msgs/msg/PoseStamped',
    TOPIC_EE_DESIRED: 'geometry_msgs/msg/PoseStamped',
    TOPIC_REF_BASE: 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    TOPIC_REF_ARM: 'trajectory_msgs/msg/JointTrajectory',
    TOPIC_CMD_WRENCH: 'geometry_msgs/msg/WrenchStamped',
    TOPIC_CMD_EFFORT: 'sensor_msgs/msg/JointState',
    TOPIC_ROTORS: 'sensor_msgs/msg/JointState',
    TOPIC_DISTURBANCE: 'geometry_msgs/msg/WrenchStamped',
    TOPIC_DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    TOPIC_DESIRED_PATH: 'visualization_msgs/msg/Marker',
}
WORLD, BASE = 'world', 'base_link'
JOINTS = ['q1', 'q2']
ROTORS = ['rotor1', 'rotor2', 'rotor3', 'rotor4']


def time_msg(ns: int) -> dict:
    """Return a builtin_interfaces/Time of `ns` [ns] as a field dict (sec, nanosec).

    :param ns: the time [ns].
    :return: {'sec', 'nanosec'}.
    """
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def header(ns: int, frame: str) -> dict:
    """Return a std_msgs/Header: stamp `ns` [ns], frame id `frame`.

    :param ns: the stamp [ns].
    :param frame: the frame id.
    :return: the field dict.
    """
    return {'stamp': time_msg(ns), 'frame_id': frame}


def _vec(v) -> dict:
    return {'x': float(v[0]), 'y': float(v[1]), 'z': float(v[2])}


def _quat(q) -> dict:
    return {'x': float(q[0]), 'y': float(q[1]), 'z': float(q[2]), 'w': float(q[3])}


def clock_msg(ns: int) -> dict:
    """Return a rosgraph_msgs/Clock at `ns` [ns].

    :param ns: the time [ns].
    :return: the field dict.
    """
    return {'clock': time_msg(ns)}


def odom_msg(ns: int, odom) -> dict:
    """Return the base's nav_msgs/Odometry at `ns` [ns].

    :param odom: a uam_core.signals.Odometry: world position [m], orientation (xyzw),
        body-frame linear [m/s] and angular [rad/s] velocity; the covariances are zero.
    :param ns: the stamp [ns].
    :return: the field dict.
    """
    zero36 = [0.0] * 36
    return {'header': header(ns, WORLD), 'child_frame_id': BASE,
            'pose': {'pose': {'position': _vec(odom.position),
                              'orientation': _quat(odom.orientation)}, 'covariance': zero36},
            'twist': {'twist': {'linear': _vec(odom.linear), 'angular': _vec(odom.angular)},
                      'covariance': zero36}}


def joint_state_msg(ns: int, names, position=(), velocity=(), effort=(), frame='') -> dict:
    """Return a sensor_msgs/JointState at `ns` [ns].

    :param ns: the stamp [ns].
    :param names: the joint names.
    :param position: the positions [rad] (may be empty).
    :param velocity: the velocities [rad/s] (may be empty).
    :param effort: the efforts [N m] (may be empty).
    :param frame: the header's frame id.
    :return: the field dict.
    """
    return {'header': header(ns, frame), 'name': list(names),
            'position': [float(x) for x in position], 'velocity': [float(x) for x in velocity],
            'effort': [float(x) for x in effort]}


def joints_msg(ns: int, joints) -> dict:
    """Return the arm's JointState (q1, q2) of a uam_core.signals.Joints at `ns` [ns].

    :param ns: the stamp [ns].
    :param joints: the joint signal (angles [rad], rates [rad/s], efforts [N m]).
    :return: the field dict.
    """
    return joint_state_msg(ns, JOINTS, joints.position, joints.velocity, joints.effort)


def pose_msg(ns: int, position, orientation) -> dict:
    """Return a geometry_msgs/PoseStamped in the world frame at `ns` [ns].

    :param ns: the stamp [ns].
    :param position: xyz [m].
    :param orientation: a quaternion xyzw.
    :return: the field dict.
    """
    return {'header': header(ns, WORLD),
            'pose': {'position': _vec(position), 'orientation': _quat(orientation)}}


def ee_pose_msg(ns: int, p, R) -> dict:
    """Return the actual end-effector pose at `ns` [ns] as a PoseStamped.

    :param ns: the stamp [ns].
    :param p: the position [m].
    :param R: the rotation matrix (3x3).
    :return: the field dict.
    """
    from uam_core.kinematics import euler_zyx
    return pose_msg(ns, p, quat_from_euler(*euler_zyx(R)))


def ee_desired_msg(ns: int, kappa_d) -> dict:
    """Return the desired end-effector pose kappa_d = [x y z phi theta psi] [m, rad].

    :param ns: the stamp [ns].
    :param kappa_d: [x y z phi theta psi] [m, rad].
    :return: the field dict.
    """
    k = [float(x) for x in kappa_d]
    return pose_msg(ns, k[0:3], quat_from_euler(k[3], k[4], k[5]))


def _twist(lin, ang_z) -> dict:
    return {'linear': _vec(lin), 'angular': {'x': 0.0, 'y': 0.0, 'z': float(ang_z)}}


def reference_base_msg(ns: int, ref) -> dict:
    """Return the base reference (MultiDOFJointTrajectory) of a References at `ns` [ns].

    x y z psi of zeta_r [m, rad] with their rates and accelerations; psi as a rotation
    about z.

    :param ns: the stamp [ns].
    :param ref: the References (uam_core.signals).
    :return: the field dict.
    """
    z, w = yaw_quat(ref.zeta[3])
    point = {'transforms': [{'translation': _vec(ref.zeta[0:3]),
                             'rotation': {'x': 0.0, 'y': 0.0, 'z': z, 'w': w}}],
             'velocities': [_twist(ref.zeta_dot[0:3], ref.zeta_dot[3])],
             'accelerations': [_twist(ref.zeta_ddot[0:3], ref.zeta_ddot[3])],
             'time_from_start': {'sec': 0, 'nanosec': 0}}
    return {'header': header(ns, WORLD), 'joint_names': ['base'], 'points': [point]}


def reference_arm_msg(ns: int, ref) -> dict:
    """Return the arm reference (JointTrajectory: q_r [rad] and two derivatives).

    :param ns: the stamp [ns].
    :param ref: the References (uam_core.signals).
    :return: the field dict.
    """
    point = {'positions': [float(ref.zeta[4]), float(ref.zeta[5])],
             'velocities': [float(ref.zeta_dot[4]), float(ref.zeta_dot[5])],
             'accelerations': [float(ref.zeta_ddot[4]), float(ref.zeta_ddot[5])],
             'effort': [], 'time_from_start': {'sec': 0, 'nanosec': 0}}
    return {'header': header(ns, WORLD), 'joint_names': list(JOINTS), 'points': [point]}


def wrench_msg(ns: int, wrench, frame=BASE) -> dict:
    """Return a WrenchStamped at `ns` [ns]: U1 [N] as force z, U2..U4 [N m] as torque.

    :param ns: the stamp [ns].
    :param wrench: U1..U4 [N, N m].
    :param frame: the frame (the body frame by default).
    :return: the field dict.
    """
    return {'header': header(ns, frame),
            'wrench': {'force': {'x': 0.0, 'y': 0.0, 'z': float(wrench[0])},
                       'torque': {'x': float(wrench[1]), 'y': float(wrench[2]),
                                  'z': float(wrench[3])}}}


def force_msg(ns: int, force) -> dict:
    """Return an external force on the UAV, xyz [N] in the world frame, as a WrenchStamped.

    :param ns: the stamp [ns].
    :param force: xyz [N], world frame.
    :return: the field dict.
    """
    return {'header': header(ns, WORLD),
            'wrench': {'force': _vec(force), 'torque': {'x': 0.0, 'y': 0.0, 'z': 0.0}}}


def effort_msg(ns: int, effort) -> dict:
    """Return the arm command: a JointState of q1, q2 with the effort [N m] only.

    :param ns: the stamp [ns].
    :param effort: the joint torques (q1, q2) [N m].
    :return: the field dict.
    """
    return joint_state_msg(ns, JOINTS, effort=effort)


def rotor_msg(ns: int, speeds) -> dict:
    """Return the rotor speeds [rad/s] as a JointState's velocities (base_link frame).

    :param ns: the stamp [ns].
    :param speeds: the four rotor speeds [rad/s].
    :return: the field dict.
    """
    return joint_state_msg(ns, ROTORS, velocity=speeds, frame=BASE)


def diagnostics_msg(ns: int, node: str, diag: dict) -> dict:
    """Return a DiagnosticArray: one DiagnosticStatus per loop of a diagnostics() dict.

    :param ns: the stamp [ns].
    :param node: the node name the statuses are named after.
    :param diag: {loop: {key: value} or value}, as a controller's ``diagnostics()``.
    :return: the field dict.
    """
    status = []
    for name, values in diag.items():
        if isinstance(values, dict):
            kv = [{'key': k, 'value': repr(float(v))} for k, v in values.items()]
        else:
            kv = [{'key': 'value', 'value': repr(float(values))}]
        status.append({'level': 0, 'name': f'{node}/{name}', 'message': '',
                       'hardware_id': 'uam', 'values': kv})
    return {'header': header(ns, ''), 'status': status}


# ---------------------------------------------------------------------------------------
# Reading back (analysis)

def rotation_from_quat(x, y, z, w):
    """Return the rotation matrix of a quaternion x, y, z, w (normalised first).

    :param x: the quaternion's x.
    :param y: its y.
    :param z: its z.
    :param w: its w.
    :return: the rotation matrix (3, 3).
    """
    import numpy as np
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
