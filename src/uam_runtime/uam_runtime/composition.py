"""Several nodes in one process: messages between them by direct call.

rclpy has no intra-process communication: nodes in one process still pass every message
through the RMW and one executor event per subscriber (about 15 events a tick for the
graph, each dearer than the computation it carries). :func:`compose` routes each topic that
one of the process's nodes publishes to the raw inputs of the others by direct call, and
makes the executor stop taking those inputs from DDS. The DDS readers stay: from outside,
the graph has the same nodes, topics, QoS and matched endpoints. /clock is delivered the
same way (:class:`ClockRelay`: each sim-time node's tick time at once, its rclpy clock
before the executor next runs callbacks).

What leaves the process goes from a sender thread, in publish order: a message on a topic
goes out on DDS when a reader outside the process is matched to it (``ros2 topic echo``,
Foxglove, a recorder of per-topic topics), and every message goes to a recorder reading the
record stream (uam_runtime.record_stream: one DDS message every few ticks instead of a
dozen a tick), which writes each to its own topic in the bag.

Consequences, by design: a message from outside the process on a routed topic (a second
publisher) is not taken by the process's nodes; a subscriber's work runs inside its
publisher's ``publish`` call (depth-first, in publish order), which is deterministic; a
node whose inputs and clock all come in-process needs no timer (one made because this rclpy
has no raw /clock reader is cancelled); a reader from outside that matches during a run gets
the topic within 0.1 s of matching (the matched-reader question is asked at most every
0.1 s, not at every publish).
"""

from __future__ import annotations

import queue
import threading
import time

from . import cdr
from .errors import NodeFailure, one_line
from .interfaces import OUTPUTS, QOS_PUB
from .node import Cached, ros_time_setter
from .record_stream import STREAM_INDEX, TOPIC_RECORD_STREAM, Batcher
from .topics import TOPIC_CLOCK, TOPIC_DIAGNOSTICS
from .visual import TOPIC_ROBOT_DESCRIPTION


def _failure(name: str, context, exc: Exception) -> BaseException:
    """Return what an in-process delivery to node `name` that raised `exc` ends the run with.

    A NodeFailure naming the node, or KeyboardInterrupt when the context was shut down
    under it (SIGINT/SIGTERM).
    """
    if not context.ok():
        return KeyboardInterrupt()
    return NodeFailure(f'{name}: {type(exc).__name__}: {one_line(exc)}')


class ClockRelay:
    """/clock for the sim-time nodes of this process, by direct call.

    Each tick's /clock sets every node's TickSync time at once (what the ticks are computed
    on). The node's rclpy clock, which only rclpy's own callbacks still read in a composed
    process (a parameter event's stamp; a timer), is set when the executor is about to run
    callbacks (:meth:`flush`, from :meth:`Composition.executor`'s ``spin_once``) instead of
    at every tick: three clocks a tick cost about 10 us. A node whose sim-time timer still
    runs (rclpy's TimeSource, and an input from outside the process) gets its clock at every
    tick.

    :param nodes: [(node, eager)] of the process's sim-time nodes.
    """

    def __init__(self, nodes):
        self._syncs = [n.tick_sync for n, _ in nodes if getattr(n, 'tick_sync', None)]
        self._eager = [ros_time_setter(n) for n, eager in nodes if eager]
        self._lazy = [ros_time_setter(n) for n, eager in nodes if not eager]
        self.names = [n.get_name() for n, _ in nodes]
        self._ns: int | None = None  # the newest time, not yet given to the lazy clocks

    def put(self, data: bytes) -> None:
        """Take one /clock message.

        :param data: its CDR bytes (the time in nanoseconds).
        """
        ns = cdr.stamp_ns(data)
        for sync in self._syncs:
            sync.clock_ns = ns
            sync.poll()  # a tick whose inputs came first (from outside the process)
        for set_ns in self._eager:
            set_ns(ns)
        self._ns = ns

    def flush(self) -> None:
        """Set the clocks that are set only when rclpy's callbacks may read them."""
        ns, self._ns = self._ns, None
        if ns is not None:
            for set_ns in self._lazy:
                set_ns(ns)


class _ClockedExecutor:
    """The process's executor, with the in-process clocks set before each spin."""

    def __init__(self, executor, relay: ClockRelay | None):
        self._executor = executor
        self._relay = relay

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Set the clocks, then one spin of the executor.

        :param timeout_sec: the longest wait for work [s] (None: until there is some).
        """
        if self._relay is not None:
            self._relay.flush()
        self._executor.spin_once(timeout_sec=timeout_sec)

    def __getattr__(self, name):
        return getattr(self._executor, name)


def _uses_sim_time(node) -> bool:
    return bool(node.get_parameter('use_sim_time').value)


def in_process_topics(names) -> dict[str, str]:
    """Return the topics published inside a process hosting the nodes `names`.

    :param names: the node names (uam_runtime.interfaces).
    :return: {topic: publishing node}, from interfaces.OUTPUTS (diagnostics left out).
    """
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

    The record stream's batches do not go through it (:class:`RecordStream` says why).

    :param depth: the most messages queued before a publish waits.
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
        """Return a publish function that hands the message to the thread.

        :param publish: the DDS publish it calls from the thread.
        :return: ``publish_later(msg)``.
        """
        put = self._queue.put

        def publish_later(msg) -> None:
            put((publish, msg))
        return publish_later

    def close(self, timeout: float = 10.0) -> None:
        """Send what is queued, then stop the thread.

        :param timeout: the longest wait for the queue to drain [s].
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
    """What :func:`compose` set up: the in-process routes, the DDS sender, the record stream.

    :param routes: {topic: [names of the nodes it is delivered to in-process]}.
    :param sender: the DdsSender of the process's publishes to readers outside it.
    :param stream: the RecordStream to the recorder.
    :param relay: the ClockRelay of the sim-time nodes, None if /clock is not in-process.
    :param counters: {node name: {topic: function returning the messages published}}.
    """

    def __init__(self, routes: dict[str, list[str]], sender: DdsSender, stream: 'RecordStream',
                 relay: ClockRelay | None = None, counters: dict | None = None):
        self.routes = routes
        self.sender = sender
        self.stream = stream
        self.relay = relay
        self._counters = counters or {}

    def executor(self, executor):
        """Return `executor` as the driving node spins it: the in-process clocks set first.

        :param executor: the process's rclpy executor.
        :return: the wrapped executor (``spin_once`` and the executor's other methods).
        """
        return _ClockedExecutor(executor, self.relay)

    def published(self, name: str) -> dict[str, int]:
        """Return what node `name` published so far.

        :param name: a node of the process.
        :return: {topic: messages published}.
        """
        return {topic: count() for topic, count in self._counters.get(name, {}).items()}

    def close(self) -> None:
        """Send the last record batch and every message queued for DDS (before the nodes go).

        :raises NodeFailure: a DDS publish failed, or the queue did not drain in time.
        """
        if self.relay is not None:
            self.relay.flush()
        self.stream.flush()
        self.sender.close()


class RecordStream:
    """The process's messages to the recorder, in batches (uam_runtime.record_stream).

    Each batch is published from the caller's thread, not the DdsSender's: a Python thread
    beside the nodes' takes the GIL each time they let it go (every compiled kernel call,
    uam_core.kernels), and a recorded composed run went 20-30% slower with the batches
    sent from one (4 alternated triples of 10 s runs, 2026-12-17).

    :param node: the node that owns the stream's publisher (the process's first).
    """

    def __init__(self, node):
        from std_msgs.msg import UInt8MultiArray

        self.publisher = node.create_publisher(UInt8MultiArray, TOPIC_RECORD_STREAM, QOS_PUB)
        self._batcher = Batcher(self.publisher.publish)
        self.active = Cached(self.publisher.get_subscription_count, 0.05, sticky=True)
        self.batch_add = self._batcher.add

    @property
    def on(self) -> bool:
        """Whether a recorder reads the stream (the answer asked last, without asking).

        :return: the answer.
        """
        return self.active.value

    def add(self, topic: str, data: bytes) -> None:
        """Record one message of `topic` (when a recorder reads the stream).

        :param topic: a topic of uam_runtime.record_stream.STREAM_TOPICS.
        :param data: the message's CDR bytes.
        """
        if self.active():
            self._batcher.add(STREAM_INDEX[topic], data)

    def tick_end(self) -> None:
        """Send the batch if it is full: the driving node calls this after each tick."""
        self._batcher.flush_full()

    def flush(self) -> None:
        """Send the batch collected so far."""
        self._batcher.flush()


# rclpy's own publishers, and the stream itself: not routed, recorded or counted here
_NOT_ROUTED = ('/rosout', '/parameter_events', TOPIC_RECORD_STREAM)


def compose(nodes, first_publish=None) -> Composition:
    """Compose `nodes`: messages between them by direct call, out of the process by DDS.

    Routes the topics published by `nodes` to the raw inputs of the others in-process,
    sends their publishes on DDS from a thread (:class:`DdsSender`) to the readers outside
    the process, and to a recorder in batches (:class:`RecordStream`).

    :param nodes: the process's UamNode objects, not yet added to an executor (created
        after ``uam_runtime.node.set_in_process_topics(in_process_topics(names))``, so
        that their in-process inputs have a depth-1 DDS reader).
    :param first_publish: ``first_publish(node, publisher)`` is called before a
        publisher's first message (uam_runtime.process: until its readers are matched).
    :return: the Composition: its ``executor(executor)`` is what the driving node spins,
        its ``published(name)`` counts each node's messages; call its ``close()`` before
        destroying the nodes.
    """
    published = {pub.topic_name: node for node in nodes for pub in node.publishers}
    routes: dict[str, list] = {}
    fed: dict[str, set[str]] = {}  # node name -> topics it gets in-process
    clocked = []  # sim-time nodes whose /clock comes in-process
    for node in nodes:
        name = node.get_name()
        for topic, callback, sub in getattr(node, 'raw_inputs', ()):
            if published.get(topic) not in (None, node):
                routes.setdefault(topic, []).append((name, node.context, callback))
                node.feed_in_process(sub)  # (done at its creation if announced)
                fed.setdefault(name, set()).add(topic)
        if TOPIC_CLOCK in published and _uses_sim_time(node) and hasattr(node, 'feed_in_process'):
            for sub in node.all_subscriptions():
                if sub.topic_name == TOPIC_CLOCK:  # the TimeSource's
                    node.feed_in_process(sub)
            clocked.append(node)
            fed.setdefault(name, set()).add(TOPIC_CLOCK)
    live_timer = set()
    for node in nodes:
        timer = getattr(node, 'tick_timer', None)
        inputs = {topic for topic, _, _ in getattr(node, 'raw_inputs', ())}
        if timer is None:
            continue
        if inputs | {TOPIC_CLOCK} <= fed.get(node.get_name(), set()):
            timer.cancel()  # its inputs come after the clock, in publish order
        else:
            live_timer.add(node.get_name())
    relay = None
    if clocked:
        relay = ClockRelay([(n, n.get_name() in live_timer) for n in clocked])
        routes[TOPIC_CLOCK] = [(', '.join(relay.names), nodes[0].context, relay.put)]
    sender = DdsSender()
    stream = RecordStream(nodes[0])
    local = {}  # topic -> readers of it in this process (fed in-process, never taken)
    for node in nodes:
        node.record_stream = stream
        for sub in node.all_subscriptions() if hasattr(node, 'all_subscriptions') else ():
            local[sub.topic_name] = local.get(sub.topic_name, 0) + 1
    counters: dict[str, dict] = {}
    for node in nodes:
        for pub in node.publishers:
            if pub.topic_name in _NOT_ROUTED:
                continue
            first = None if first_publish is None else \
                (lambda _n=node, _p=pub: first_publish(_n, _p))
            pub.publish = _publish_in_process(
                pub, sender.wrap(pub.publish), local.get(pub.topic_name, 0), stream,
                routes.get(pub.topic_name, ()), first)
            if pub.topic_name != TOPIC_ROBOT_DESCRIPTION:  # once, before this (latched)
                counters.setdefault(node.get_name(), {})[pub.topic_name] = pub.publish.count
    return Composition({topic: [n for n, _, _ in calls] for topic, calls in routes.items()},
                       sender, stream, relay, counters)


def _publish_in_process(pub, publish, readers: int, stream: RecordStream, calls, first):
    """Return the publish function of one of the process's publishers.

    It records the message, sends it on DDS if a reader outside the process is matched (a
    reader of our own is fed by direct call and never taken from), delivers it to this
    process's subscribers and counts it.

    One function per message and no other call on the way to the subscribers' callbacks:
    a tick has about a dozen messages, and each Python call on their way costs the tick.

    :param pub: the rclpy Publisher; ``publish`` its DDS publish (through the sender).
    :param readers: the readers of its topic in this process.
    :param calls: (node name, context, callback) of each in-process subscriber.
    :param first: called before the first message, or None.
    :return: the publish function; its ``count()`` is the number of messages published.
    """
    topic = pub.topic_name
    index = STREAM_INDEX.get(topic)
    callbacks = tuple(cb for _, _, cb in calls)
    owner = {id(cb): (name, context) for name, context, cb in calls}
    ask = pub.get_subscription_count
    monotonic = time.monotonic
    n = 0
    outside, next_ask = False, 0.0

    def publish_in_process(msg) -> None:
        nonlocal n, outside, next_ask
        if n == 0 and first is not None:
            first()
        n += 1
        if index is not None and (stream.active.value or stream.active()):
            stream.batch_add(index, msg)
        now = monotonic()
        if now >= next_ask:  # asked at most every 0.1 s (about 3 us a question)
            outside, next_ask = ask() > readers, now + 0.1
        if outside:
            publish(msg)
        if callbacks:
            try:
                for call in callbacks:
                    call(msg)
            except NodeFailure:
                raise
            except Exception as exc:  # noqa: BLE001 - one line naming the node
                name, context = owner[id(call)]
                failure = _failure(name, context, exc)
                raise failure from (None if isinstance(failure, KeyboardInterrupt) else exc)

    publish_in_process.count = lambda: n
    return publish_in_process
