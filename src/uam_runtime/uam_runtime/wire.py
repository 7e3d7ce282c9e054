"""uam_core signals <-> the serialized messages of the graph's per-tick topics.

The field conventions are those of uam_runtime.topics (what batch mode records), so a graph
bag and a batch bag carry the same bytes (tests/test_cdr.py). Every conversion copies
float64 to float64: a signal survives the trip bit for bit; the base reference's yaw
travels as a quaternion (z, w) exactly as ``References.wire()`` models it.

``Wire`` holds a node's message templates (encode); the ``*_from_bytes`` functions decode
whatever a publisher sent and raise ValueError if it does not have the documented shape.
No rclpy here: the nodes hand these bytes to ``Publisher.publish`` and take them from
``raw=True`` subscriptions.
"""

from __future__ import annotations

import math

import numpy as np

from uam_core.kinematics import euler_zyx
from uam_core.signals import (Joints, Measurement, Odometry, References, decode_state,
                              quat_from_euler, yaw_from_quat, yaw_quat)

from . import cdr
from .topics import BASE, JOINTS, ROTORS, WORLD

JOINT_NAMES = tuple(JOINTS)
ROTOR_NAMES = tuple(ROTORS)
REF_BASE_JOINT = 'base'
_NAN2 = (math.nan, math.nan)
_NAN4 = (math.nan,) * 4
_NAN_KAPPA = np.full(6, math.nan)


def _floats(values) -> list:
    """Return a list of Python floats of an array or a sequence.

    ``ndarray.tolist`` for an array: iterating it would make numpy scalars, each dearer to
    pack than a float.
    """
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


class Wire:
    """One node's templates of the messages it publishes each tick."""

    def __init__(self):
        self._clock = cdr.clock()
        self._odom = cdr.odometry(WORLD, BASE)
        self._joints = cdr.joint_state(JOINT_NAMES, '', position=2, velocity=2, effort=2)
        self._base = cdr.multi_dof_trajectory(WORLD, REF_BASE_JOINT)
        self._arm = cdr.joint_trajectory(WORLD, JOINT_NAMES)
        self._pose = cdr.pose_stamped(WORLD)
        self._wrench = cdr.wrench_stamped(BASE)
        self._effort = cdr.joint_state(JOINT_NAMES, '', effort=2)
        self._force = cdr.wrench_stamped(WORLD)
        self._rotors = cdr.joint_state(ROTOR_NAMES, BASE, velocity=4)

    def clock(self, ns: int) -> bytes:
        """rosgraph_msgs/Clock.

        :param ns: the time [ns].
        :return: the CDR bytes.
        """
        return self._clock.encode(ns)

    def odom(self, odom: Odometry, ns: int) -> bytes:
        """nav_msgs/Odometry of the base: world pose, body-frame twist (child base_link).

        :param odom: the base's odometry signal (uam_core.signals.Odometry).
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        return self._odom.encode(ns, (*odom.position, *odom.orientation),
                                 (*odom.linear, *odom.angular))

    def joints(self, joints: Joints, ns: int) -> bytes:
        """sensor_msgs/JointState of q1, q2: position, velocity, applied effort.

        :param joints: the arm's joint signal (uam_core.signals.Joints).
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        return self._joints.encode(ns, joints.position, joints.velocity, joints.effort)

    def refs(self, ref: References, ns: int) -> tuple[bytes, bytes]:
        """Return the base and arm references of zeta_r = [x y z psi q1 q2] [m, rad].

        x y z psi and their derivatives go into the base reference
        (trajectory_msgs/MultiDOFJointTrajectory, yaw as a quaternion), q1 q2 into the arm
        reference (trajectory_msgs/JointTrajectory).

        :param ref: the References (zeta_r, its rate and acceleration).
        :param ns: the stamp [ns].
        :return: (base bytes, arm bytes).
        """
        z, dz, ddz = _floats(ref.zeta), _floats(ref.zeta_dot), _floats(ref.zeta_ddot)
        qz, qw = yaw_quat(z[3])
        base = self._base.encode(ns, (z[0], z[1], z[2], 0.0, 0.0, qz, qw),
                                 (dz[0], dz[1], dz[2], 0.0, 0.0, dz[3]),
                                 (ddz[0], ddz[1], ddz[2], 0.0, 0.0, ddz[3]))
        arm = self._arm.encode(ns, z[4:6], dz[4:6], ddz[4:6])
        return base, arm

    def pose_euler(self, pose6, ns: int) -> bytes:
        """geometry_msgs/PoseStamped of [x y z phi theta psi] (ZYX).

        :param pose6: [x y z phi theta psi] [m, rad].
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        x, y, z, phi, theta, psi = _floats(pose6)
        return self._pose.encode(ns, (x, y, z, *quat_from_euler(phi, theta, psi)))

    def pose_matrix(self, p, R, ns: int) -> bytes:
        """Return a geometry_msgs/PoseStamped of a position [m] and rotation matrix.

        The orientation is the quaternion of its ZYX angles, as
        uam_runtime.topics.ee_pose_msg writes it.

        :param p: the position (3,) [m].
        :param R: the rotation matrix (3, 3).
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        x, y, z = _floats(p[:3])
        return self._pose.encode(ns, (x, y, z, *quat_from_euler(*euler_zyx(R))))

    def wrench_cmd(self, U, ns: int) -> bytes:
        """geometry_msgs/WrenchStamped, body frame: force.z = U1, torque = U2..U4.

        :param U: U1..U4 [N, N m].
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        u1, u2, u3, u4 = _floats(U)
        return self._wrench.encode(ns, (0.0, 0.0, u1, u2, u3, u4))

    def effort_cmd(self, tau, ns: int) -> bytes:
        """sensor_msgs/JointState of q1, q2 with the effort field only.

        :param tau: the joint torques (q1, q2) [N m].
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        return self._effort.encode(ns, _floats(tau[:2]))

    def world_force(self, f, ns: int) -> bytes:
        """Return an external force on the UAV [N] as a world-frame WrenchStamped.

        :param f: the force xyz [N], world frame.
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        fx, fy, fz = _floats(f[:3])
        return self._force.encode(ns, (fx, fy, fz, 0.0, 0.0, 0.0))

    def rotor_speeds(self, speeds, ns: int) -> bytes:
        """Return the rotor speeds [rad/s]: rotor1..rotor4's JointState velocities.

        :param speeds: the four rotor speeds [rad/s].
        :param ns: the stamp [ns].
        :return: the CDR bytes.
        """
        return self._rotors.encode(ns, _floats(speeds))


def diagnostics_bytes(tree: dict) -> bytes:
    """A DiagnosticArray from its field tree (uam_runtime.topics.diagnostics_msg).

    :param tree: the message's field tree.
    :return: the CDR bytes.
    """
    h = tree['header']
    ns = h['stamp']['sec'] * 1_000_000_000 + h['stamp']['nanosec']
    return cdr.diagnostic_array(ns, h['frame_id'], [
        (s['level'], s['name'], s['message'], s['hardware_id'],
         [(kv['key'], kv['value']) for kv in s['values']]) for s in tree['status']])


def controller_diagnostics(ns: int, node: str, diag: dict) -> bytes:
    """Return the DiagnosticArray of a controller's ``diagnostics()`` dict, serialized.

    The bytes of ``diagnostics_bytes(uam_runtime.topics.diagnostics_msg(ns, node, diag))``
    (tests/test_cdr.py), without the field tree in between.

    :param ns: the stamp [ns].
    :param node: the node name the statuses are named after.
    :param diag: {loop: {key: value} or value}.
    :return: the CDR bytes.
    """
    statuses = []
    for name, values in diag.items():
        if isinstance(values, dict):
            kv = [(k, repr(float(v))) for k, v in values.items()]
        else:
            kv = [('value', repr(float(values)))]
        statuses.append((0, f'{node}/{name}', '', 'uam', kv))
    return cdr.diagnostic_array(ns, '', statuses)


def _decoded_once(decode):
    """Return `decode` with a one-entry cache on the bytes object itself.

    In a process hosting several nodes one message object reaches each of them
    (uam_runtime.composition) and is decoded once. The results are immutable; holding the
    last object keeps its id unique.
    """
    last: list = [None, None]

    def decode_once(data: bytes):
        if data is last[0]:
            return last[1]
        out = decode(data)
        last[0], last[1] = data, out
        return out
    decode_once.__name__, decode_once.__doc__ = decode.__name__, decode.__doc__
    return decode_once


# The layouts the graph's own publishers write (Wire): read by Template.match, one struct
# per block; any other layout of the same message type by the general readers of cdr.
_LAYOUT = Wire()


@_decoded_once
def odom_from_bytes(data: bytes) -> tuple[int, Odometry]:
    """Return (stamp [ns], the base's Odometry signal) of a nav_msgs/Odometry.

    :param data: the CDR bytes.
    :return: (stamp [ns], uam_core.signals.Odometry).
    :raises ValueError: if malformed.
    """
    fast = _LAYOUT._odom.match(data)
    if fast is not None:
        ns, (pose, twist) = fast
    else:
        ns, pose, twist = cdr.read_odometry(data)
    return ns, Odometry(pose[0:3], pose[3:7], twist[0:3], twist[3:6])


@_decoded_once
def joints_from_bytes(data: bytes) -> tuple[int, Joints]:
    """A state must carry q1, q2 completely (the effort is optional).

    :param data: the CDR bytes of a sensor_msgs/JointState.
    :return: (stamp [ns], uam_core.signals.Joints).
    :raises ValueError: if it does not carry two positions and two velocities (or is malformed).
    """
    fast = _LAYOUT._joints.match(data)
    if fast is not None:
        ns, (pos, vel, eff) = fast
        return ns, Joints(pos, vel, eff)
    ns, _, pos, vel, eff = cdr.read_joint_state(data)
    if len(pos) != 2 or len(vel) != 2:
        raise ValueError('joint state needs 2 positions and 2 velocities')
    return ns, Joints(pos, vel, eff if len(eff) == 2 else (0.0, 0.0))


def measurement(t: float, odom: Odometry, joints: Joints):
    """Return ``uam_core.signals.decode_state(t, odom, joints)``, once for the same messages.

    In a process hosting several nodes the CLIK and the controllers decode the same tick's
    odometry object (:func:`odom_from_bytes` gives each node the same object): its part of
    the Measurement (pose, velocity, Euler angles and rates) is computed once, and each
    node gets its own joints (the quadrotor controller none: NaN). No node changes a
    Measurement.

    :param t: the tick's time [s].
    :param odom: the decoded odometry.
    :param joints: the decoded joint state.
    :return: the Measurement.
    """
    last = _last_measurement
    if last[0] is odom and last[1] == t:
        m = last[2]
        if m.q is joints.position and m.dq is joints.velocity:
            return m
        # the fields decode_state takes from the joint state, the rest as decoded
        return Measurement(t, m.position, m.velocity, m.euler, m.euler_rate,
                           joints.position, joints.velocity)
    m = decode_state(t, odom, joints)
    last[:] = (odom, t, m)
    return m


_last_measurement: list = [None, None, None]


def refs_from_bytes(t: float, base: bytes | None, arm: bytes | None) -> References:
    """The References a controller computes with: identical to ``References.wire()``.

    A controller takes only the part it uses; the other part, and kappa_d (which no
    controller uses), are NaN, so that a use of them would show at once. zeta_r and its
    derivatives are tuples of six floats, as ``References.wire()`` makes them.

    :param t: the tick's time [s].
    :param base: the base reference's CDR bytes (None: not used).
    :param arm: the arm reference's CDR bytes (None: not used).
    :return: the References.
    :raises ValueError: if a reference is malformed or non-finite.
    """
    zeta, dzeta, ddzeta = list(_NAN4), list(_NAN4), list(_NAN4)
    if base is not None:
        fast = _LAYOUT._base.match(base)
        if fast is not None:
            tr, v, a = fast[1]
        else:
            _, tr, v, a = cdr.read_multi_dof_trajectory(base)
        zeta = [tr[0], tr[1], tr[2], yaw_from_quat(tr[5], tr[6])]
        dzeta = [v[0], v[1], v[2], v[5]]
        ddzeta = [a[0], a[1], a[2], a[5]]
    qa = dqa = ddqa = _NAN2
    if arm is not None:
        fast = _LAYOUT._arm.match(arm)
        if fast is not None:
            qa, dqa, ddqa = fast[1]
        else:
            _, _, qa, dqa, ddqa = cdr.read_joint_trajectory(arm)
        if not len(qa) == len(dqa) == len(ddqa) == 2:
            raise ValueError('arm reference needs one point with 2 positions/velocities/'
                             'accelerations')
    # Tuples of floats, as References.wire() gives batch mode: the controllers index them
    # at every tick, and a numpy element would make every later operation a numpy scalar's
    # (several times slower than a float's; the same IEEE result).
    return References(t, (*zeta, *qa), (*dzeta, *dqa), (*ddzeta, *ddqa), _NAN_KAPPA.copy())


def wrench_cmd_from_bytes(data: bytes) -> np.ndarray:
    """Return U1..U4 [N, N m] of a WrenchStamped command.

    :param data: the CDR bytes.
    :return: U1..U4 (4,) [N, N m].
    :raises ValueError: if non-finite or not a pure thrust + torque.
    """
    fast = _LAYOUT._wrench.match(data)
    _, (fx, fy, fz, tx, ty, tz) = ((fast[0], fast[1][0]) if fast is not None
                                   else cdr.read_wrench_stamped(data))
    isfinite = math.isfinite  # (on the floats: numpy's isfinite().all() costs several us)
    if not (isfinite(fz) and isfinite(tx) and isfinite(ty) and isfinite(tz)):
        raise ValueError(f'non-finite wrench {[fz, tx, ty, tz]}')
    U = np.array((fz, tx, ty, tz))
    if not (isfinite(fx) and isfinite(fy)) or fx or fy:
        raise ValueError(f'wrench has a lateral force ({fx}, {fy}): U1 is body force z only')
    return U


def effort_cmd_from_bytes(data: bytes) -> np.ndarray:
    """Gamma (q1, q2); raises ValueError if malformed or non-finite.

    :param data: the CDR bytes of a sensor_msgs/JointState.
    :return: the joint torques (q1, q2) (2,) [N m].
    :raises ValueError: if malformed or non-finite.
    """
    fast = _LAYOUT._effort.match(data)
    if fast is not None:
        names, eff = JOINT_NAMES, fast[1][0]
    else:
        _, names, _, _, eff = cdr.read_joint_state(data)
    if len(eff) != 2:
        raise ValueError(f'expected 2 efforts, got {len(eff)}')
    if names and names != JOINT_NAMES:
        raise ValueError(f'joint names {list(names)} are not {list(JOINT_NAMES)}')
    if not (math.isfinite(eff[0]) and math.isfinite(eff[1])):
        raise ValueError(f'non-finite effort {list(eff)}')
    return np.array(eff)
