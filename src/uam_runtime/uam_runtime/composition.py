"""Several nodes in one process: messages between them by direct call.

rclpy has no intra-process communication: nodes in one process still pass every message
through the RMW and one executor event per subscriber (about 15 events a tick for the
graph, each dearer than the computation it carries). :func:`compose` routes each topic that
one of the process's nodes publishes to the raw inputs of the others by direct call, and
makes the executor stop taking those inputs from DDS. The DDS readers stay: from outside,
the graph has the same nodes, topics, QoS and matched endpoints. /clock is delivered the
same way, by setting each sim-time node's ROS time.

What leaves the process goes from a sender thread, in publish order: a message on a topic
goes out on DDS when a reader outside the process is matched to it (``ros2 topic echo``,
Foxglove, a recorder of per-topic topics), and every message goes to a recorder reading the
record stream (uam_runtime.record_stream: one DDS message every few ticks instead of a
dozen a tick), which writes each to its own topic in the bag.

Consequences, by design: a message from outside the process on a routed topic (a second
publisher) is not taken by the process's nodes; a subscriber's work runs inside its
publisher's ``publish`` call (depth-first, in publish order), which is deterministic; a
node whose inputs and clock all come in-process needs no timer, so its timer is cancelled;
a reader from outside that matches during a run gets the topic within 0.1 s of matching
(the matched-reader question is asked at most every 0.1 s, not at every publish).
"""

from __future__ import annotations

import queue
import threading

from rclpy.clock import ClockType
from rclpy.time import Time

from . import cdr
from .errors import NodeFailure, one_line
from .interfaces import OUTPUTS, QOS_PUB
from .node import Cached
from .record_stream import STREAM_INDEX, TOPIC_RECORD_STREAM, Batcher
from .topics import TOPIC_CLOCK, TOPIC_DIAGNOSTICS


def _deliver(node, callback):
    """`callback` with any error but a NodeFailure turned into one naming `node` (or into
    KeyboardInterrupt when the context was shut down under it: SIGINT/SIGTERM)."""
    name, context = node.get_name(), node.context

    def call(data: bytes) -> None:
        try:
            callback(data)
        except NodeFailure:
            raise
        except Exception as exc:  # noqa: BLE001 - one line naming the node
            if not context.ok():
                raise KeyboardInterrupt from None
            raise NodeFailure(f'{name}: {type(exc).__name__}: {one_line(exc)}') from exc
    return call


def _clock_setter(node):
    clock = node.get_clock()
    sync = getattr(node, 'tick_sync', None)
    try:  # what Clock.set_ros_time_override does, without building a Time (9 us -> 2 us)
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        handle, point = clock.handle, _rclpy.rcl_time_point_t
        handle.set_ros_time_override  # noqa: B018 - present in this rclpy?
    except (ImportError, AttributeError):
        handle = None

    def set_time(data: bytes) -> None:
        ns = cdr.stamp_ns(data)
        if handle is not None:
            with handle:
                handle.set_ros_time_override(point(ns, ClockType.ROS_TIME))
        else:
            clock.set_ros_time_override(Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))
        if sync is not None:
            sync.clock_ns = ns
    return set_time


def _uses_sim_time(node) -> bool:
    return bool(node.get_parameter('use_sim_time').value)


def in_process_topics(names) -> dict[str, str]:
    """{topic: publishing node} for a process hosting the nodes `names` (interfaces.OUTPUTS)."""
    return {topic: name for name in names for topic in OUTPUTS.get(name, ())
            if topic != TOPIC_DIAGNOSTICS}


class DdsSender:
    """The DDS side of the process's publishes, from a thread of its own.

    A publish to a reader in another process (the recorder) costs its caller about 30 us
    in Fast DDS (shared-memory transport, reliable), more than the computation of a node's
    tick; rclpy releases the GIL while it sends, so a thread sends while the nodes compute
    (4 publishes and 116 us of Python work: 163 us inline, 122 us with the thread). FIFO:
    the messages go out in publish order; bounded, so that a sender that falls behind holds
    the publishing nodes back. Nothing is lost to a slow reader: the publishers keep all
    (uam_runtime.interfaces.QOS_PUB) until every reliable reader has acknowledged.
    """

    def __init__(self, depth: int = 4000):
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name='uam-dds-sender', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        get = self._queue.get
        while True:
            item = get()
            if item is None:
                return
            publish, msg = item
            try:
                publish(msg)
            except Exception as exc:  # noqa: BLE001 - kept, reported by close()
                if self.error is None:
                    self.error = exc

    def wrap(self, publish):
        """A publish function that hands the message to the thread."""
        put = self._queue.put

        def publish_later(msg) -> None:
            put((publish, msg))
        return publish_later

    def close(self, timeout: float = 10.0) -> None:
        """Send what is queued, then stop the thread.

        :raises NodeFailure: a publish failed, or the queue did not drain within `timeout`.
        """
        self._queue.put(None)
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise NodeFailure(f'uam_container: {self._queue.qsize()} messages not sent '
                              f'within {timeout:g} s')
        if self.error is not None:
            raise NodeFailure(f'uam_container: a DDS publish failed: '
                              f'{type(self.error).__name__}: {one_line(self.error)}')


class Composition:
    """What :func:`compose` set up: the in-process routes, the DDS sender, the record stream."""

    def __init__(self, routes: dict[str, list[str]], sender: DdsSender, stream: 'RecordStream'):
        self.routes = routes  # {topic: [names of the nodes it is delivered to in-process]}
        self.sender = sender
        self.stream = stream

    def close(self) -> None:
        """Send the last record batch and every message still queued for DDS (before the
        nodes are destroyed)."""
        self.stream.flush()
        self.sender.close()


class RecordStream:
    """The process's messages to the recorder, in batches (uam_runtime.record_stream).

    :param node: the node that owns the stream's publisher (the process's first).
    :param sender: the DdsSender that publishes each batch.
    """

    def __init__(self, node, sender: DdsSender):
        from std_msgs.msg import UInt8MultiArray

        self.publisher = node.create_publisher(UInt8MultiArray, TOPIC_RECORD_STREAM, QOS_PUB)
        self._batcher = Batcher(sender.wrap(self.publisher.publish))
        self.active = Cached(self.publisher.get_subscription_count, 0.05, sticky=True)

    def add(self, topic: str, data: bytes) -> None:
        """Record one message of `topic` (when a recorder reads the stream)."""
        if self.active():
            self._batcher.add(STREAM_INDEX[topic], data)

    def flush(self) -> None:
        """Send the batch collected so far."""
        self._batcher.flush()


def compose(nodes) -> Composition:
    """Route the topics published by `nodes` to the raw inputs of the others in-process,
    send their publishes on DDS from a thread (:class:`DdsSender`) to the readers outside the
    process, and to a recorder in batches (:class:`RecordStream`).

    :param nodes: the process's UamNode objects, not yet added to an executor (created
        after ``uam_runtime.node.set_in_process_topics(in_process_topics(names))``, so
        that their in-process inputs have a depth-1 DDS reader).
    :return: the Composition; call its ``close()`` before destroying the nodes.
    """
    published = {pub.topic_name: node for node in nodes for pub in node.publishers}
    routes: dict[str, list] = {}
    fed: dict[str, set[str]] = {}  # node name -> topics it gets in-process
    for node in nodes:
        name = node.get_name()
        for topic, callback, sub in getattr(node, 'raw_inputs', ()):
            if published.get(topic) not in (None, node):
                routes.setdefault(topic, []).append((name, _deliver(node, callback)))
                node.feed_in_process(sub)  # (done at its creation if announced)
                fed.setdefault(name, set()).add(topic)
        if TOPIC_CLOCK in published and _uses_sim_time(node) and hasattr(node, 'feed_in_process'):
            for sub in node.all_subscriptions():
                if sub.topic_name == TOPIC_CLOCK:  # the TimeSource's
                    node.feed_in_process(sub)
            routes.setdefault(TOPIC_CLOCK, []).append((name, _clock_setter(node)))
            fed.setdefault(name, set()).add(TOPIC_CLOCK)
    sender = DdsSender()
    stream = RecordStream(nodes[0], sender)
    local = {}  # topic -> readers of it in this process (fed in-process, never taken)
    for node in nodes:
        node.record_stream = stream
        for sub in node.all_subscriptions() if hasattr(node, 'all_subscriptions') else ():
            local[sub.topic_name] = local.get(sub.topic_name, 0) + 1
    for node in nodes:
        for pub in node.publishers:
            if pub.topic_name in ('/rosout', '/parameter_events', TOPIC_RECORD_STREAM):
                continue  # rclpy's own, and the stream itself
            calls = tuple(cb for _, cb in routes.get(pub.topic_name, ()))
            readers = local.get(pub.topic_name, 0)
            outside = Cached(lambda _p=pub, _n=readers: _p.get_subscription_count() > _n, 0.1)
            pub.publish = _publish_and_call(sender.wrap(pub.publish), outside, stream,
                                            pub.topic_name, calls)
    for node in nodes:
        timer = getattr(node, 'tick_timer', None)
        inputs = {topic for topic, _, _ in getattr(node, 'raw_inputs', ())}
        if timer is not None and inputs | {TOPIC_CLOCK} <= fed.get(node.get_name(), set()):
            timer.cancel()  # its inputs come after the clock, in publish order
    return Composition({topic: [n for n, _ in calls] for topic, calls in routes.items()},
                       sender, stream)


def _publish_and_call(publish, outside, stream: RecordStream, topic: str, calls):
    """A publish that records the message, sends it on DDS if a reader outside the process
    is matched (a reader of our own is fed by direct call and never taken from), then
    delivers it to this process's subscribers."""
    record = stream.add if topic in STREAM_INDEX else None

    def publish_in_process(msg) -> None:
        if record is not None:
            record(topic, msg)
        if outside():
            publish(msg)
        for call in calls:
            call(msg)
    return publish_in_process
