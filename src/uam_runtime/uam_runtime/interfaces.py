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

from .topics import (TOPIC_CLOCK, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH, TOPIC_DESIRED_PATH,
                     TOPIC_DIAGNOSTICS, TOPIC_DISTURBANCE, TOPIC_EE_DESIRED, TOPIC_EE_POSE,
                     TOPIC_JOINTS, TOPIC_ODOM, TOPIC_REF_ARM, TOPIC_REF_BASE, TOPIC_ROTORS)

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
    CLIK: (TOPIC_REF_BASE, TOPIC_REF_ARM, TOPIC_EE_DESIRED, TOPIC_DESIRED_PATH),
    QUAD: (TOPIC_CMD_WRENCH, TOPIC_DIAGNOSTICS),
    ARM: (TOPIC_CMD_EFFORT, TOPIC_DIAGNOSTICS),
}

# Reliable and volatile: every tick's message is delivered to every matched reader, and a
# plain default-QoS subscriber (reliable, volatile, depth 10) is compatible.
# Publishers keep all: a keep-last writer drops its oldest message even when a slow reader
# (the recorder, on a busy machine or behind the composed graph) has not acknowledged it
# yet (a 30 s composed run lost up to 800 messages a topic with a keep-last 1000 history,
# none with keep-all); a keep-all writer keeps each one until every reliable reader has it.
# Subscriptions keep the last 1000 ticks: what a node has not taken yet.
DEPTH = 1000
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                 reliability=ReliabilityPolicy.RELIABLE)
QOS_PUB = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
# The plant watches the base reference (the last tick the CLIK answered), to tell a silent
# CLIK from silent controllers when a tick times out: the newest one is enough.
QOS_WATCH = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE)
# /robot_description as robot_state_publisher offers it (uam_runtime.visual.LATCHED_QOS):
# a reader that joins later (a viewer opened mid-run) still gets the last message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
