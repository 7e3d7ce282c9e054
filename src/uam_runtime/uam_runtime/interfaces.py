"""The graph's nodes, what each one takes and publishes per tick, and the QoS of both.

The topic names and message contents are in :mod:`uam_runtime.topics` (no rclpy); this
module adds the message classes and QoS profiles the nodes create their endpoints with.
"""

from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from nav_msgs.msg import Odometry as OdometryMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from uam_core import params as uam_params
from uam_core.signals import Joints

from .topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH, TOPIC_DIAGNOSTICS,
                     TOPIC_DISTURBANCE, TOPIC_EE_DESIRED, TOPIC_EE_POSE, TOPIC_JOINTS,
                     TOPIC_ODOM, TOPIC_REF_ARM, TOPIC_REF_BASE, TOPIC_ROTORS)

SIM, CLIK, QUAD, ARM, RECORDER = uam_params.NODE_NAMES
NODES = (SIM, CLIK, QUAD, ARM)

# The quadrotor controller takes no joint state: NaN, so that a use would show at once.
NO_JOINTS = Joints((math.nan, math.nan), (math.nan, math.nan), (0.0, 0.0))

# What each node takes per tick: (input name, topic, message type). Only what its uam_core
# block uses (the quadrotor controller no joint state or arm reference, the arm controller
# no base reference): every reader of a topic costs its publisher a delivery, on the tick's
# critical path. Before tick 0 the plant waits for the subscriptions of its own topics
# (odom, joint states) that this table lists.
INPUTS = {
    CLIK: (('odom', TOPIC_ODOM, OdometryMsg), ('joints', TOPIC_JOINTS, JointState)),
    QUAD: (('odom', TOPIC_ODOM, OdometryMsg), ('base', TOPIC_REF_BASE, MultiDOFJointTrajectory)),
    ARM: (('odom', TOPIC_ODOM, OdometryMsg), ('joints', TOPIC_JOINTS, JointState),
          ('arm', TOPIC_REF_ARM, JointTrajectory)),
}

# What each node publishes (the in-process delivery of uam_runtime.composition routes a
# topic inside a process only when its publisher is one of the process's nodes).
OUTPUTS = {
    SIM: (TOPIC_CLOCK, TOPIC_ODOM, TOPIC_JOINTS, TOPIC_EE_POSE, TOPIC_ROTORS, TOPIC_DISTURBANCE,
          TOPIC_DIAGNOSTICS),
    CLIK: (TOPIC_REF_BASE, TOPIC_REF_ARM, TOPIC_EE_DESIRED),
    QUAD: (TOPIC_CMD_WRENCH, TOPIC_DIAGNOSTICS),
    ARM: (TOPIC_CMD_EFFORT, TOPIC_DIAGNOSTICS),
}

# Reliable, volatile, keep-last: every tick's message is delivered to a matched reader, and
# a plain default-QoS subscriber (reliable, volatile, depth 10) is compatible. The history is
# deep because a reliable writer drops what falls out of it even if a slow reader (the
# recorder, on a busy machine) has not acknowledged it yet: 1000 ticks of slack.
DEPTH = 1000
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                 reliability=ReliabilityPolicy.RELIABLE)
# The base reference also stays with its publisher for a late subscriber (the plant asks
# for the last ones when a tick times out, to tell a silent CLIK from silent controllers);
# compatible with volatile subscribers.
QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
