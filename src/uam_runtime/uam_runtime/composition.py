"""Several nodes in one process: messages between them by direct call.

rclpy has no intra-process communication: nodes in one process still pass every message
through the RMW and one executor event per subscriber (about 15 events a tick for the
graph, each dearer than the computation it carries). :func:`compose` routes each topic that
one of the process's nodes publishes to the raw inputs of the others by direct call, right
after the DDS publish (so a recorder or any outside subscriber sees the same messages in the
same order), and makes the executor stop taking those inputs from DDS. The DDS readers stay:
from outside, the graph has the same nodes, topics, QoS and matched endpoints. /clock is
delivered the same way, by setting each sim-time node's ROS time.

Consequences, by design: a message from outside the process on a routed topic (a second
publisher) is not taken by the process's nodes; a subscriber's work runs inside its
publisher's ``publish`` call (depth-first, in publish order), which is deterministic; a
node whose inputs and clock all come in-process needs no timer, so its timer is cancelled.
"""

from __future__ import annotations

from rclpy.clock import ClockType
from rclpy.time import Time

from . import cdr
from .errors import NodeFailure, one_line
from .interfaces import OUTPUTS
from .topics import TOPIC_CLOCK, TOPIC_DIAGNOSTICS


def _deliver(name: str, callback):
    """`callback` with any error but a NodeFailure turned into one naming `name`."""
    def call(data: bytes) -> None:
        try:
            callback(data)
        except NodeFailure:
            raise
        except Exception as exc:  # noqa: BLE001 - one line naming the node
            raise NodeFailure(f'{name}: {type(exc).__name__}: {one_line(exc)}') from exc
    return call


def _clock_setter(node):
    clock = node.get_clock()

    def set_time(data: bytes) -> None:
        clock.set_ros_time_override(Time(nanoseconds=cdr.stamp_ns(data),
                                         clock_type=ClockType.ROS_TIME))
    return set_time


def _uses_sim_time(node) -> bool:
    return bool(node.get_parameter('use_sim_time').value)


def in_process_topics(names) -> dict[str, str]:
    """{topic: publishing node} for a process hosting the nodes `names` (interfaces.OUTPUTS)."""
    return {topic: name for name in names for topic in OUTPUTS.get(name, ())
            if topic != TOPIC_DIAGNOSTICS}


def compose(nodes) -> dict[str, list[str]]:
    """Route the topics published by `nodes` to the raw inputs of the others in-process.

    :param nodes: the process's UamNode objects, not yet added to an executor (created
        after ``uam_runtime.node.set_in_process_topics(in_process_topics(names))``, so
        that their in-process inputs have a depth-1 DDS reader).
    :return: {topic: [names of the nodes it is delivered to in-process]}.
    """
    published = {pub.topic_name: node for node in nodes for pub in node.publishers}
    routes: dict[str, list] = {}
    fed: dict[str, set[str]] = {}  # node name -> topics it gets in-process
    for node in nodes:
        name = node.get_name()
        for topic, callback, sub in getattr(node, 'raw_inputs', ()):
            if published.get(topic) not in (None, node):
                routes.setdefault(topic, []).append((name, _deliver(name, callback)))
                node.feed_in_process(sub)  # (done at its creation if announced)
                fed.setdefault(name, set()).add(topic)
        if TOPIC_CLOCK in published and _uses_sim_time(node) and hasattr(node, 'feed_in_process'):
            for sub in node.all_subscriptions():
                if sub.topic_name == TOPIC_CLOCK:  # the TimeSource's
                    node.feed_in_process(sub)
            routes.setdefault(TOPIC_CLOCK, []).append((name, _clock_setter(node)))
            fed.setdefault(name, set()).add(TOPIC_CLOCK)
    for node in nodes:
        for pub in node.publishers:
            calls = tuple(cb for _, cb in routes.get(pub.topic_name, ()))
            if calls:
                pub.publish = _publish_and_call(pub.publish, calls)
    for node in nodes:
        timer = getattr(node, 'tick_timer', None)
        inputs = {topic for topic, _, _ in getattr(node, 'raw_inputs', ())}
        if timer is not None and inputs | {TOPIC_CLOCK} <= fed.get(node.get_name(), set()):
            timer.cancel()  # its inputs come after the clock, in publish order
    return {topic: [n for n, _ in calls] for topic, calls in routes.items()}


def _publish_and_call(publish, calls):
    def publish_in_process(msg) -> None:
        publish(msg)
        for call in calls:
            call(msg)
    return publish_in_process
