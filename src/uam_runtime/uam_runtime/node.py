"""The base class of the graph's nodes: an rclpy Node with per-tick raw inputs.

A node's per-tick inputs are raw subscriptions (CDR bytes, decoded by uam_runtime.wire for
the one tick that is computed). They are created with :meth:`UamNode.create_raw_input`, so
that :mod:`uam_runtime.composition` can feed them by direct call when their publisher runs
in the same process: the DDS reader then stays (the graph looks the same from outside:
same subscriptions, QoS, matching) but the executor no longer takes from it, as rclcpp's
intra-process communication does with ``ignore_local_publications``.
"""

from __future__ import annotations

import functools
import time
from typing import Callable

from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile

from .errors import NodeFailure, StartupError, one_line
from .interfaces import INPUTS, QOS
from .ticks import TickSync, _unpack_stamp
from .topics import TOPIC_CLOCK


_ROS_TIME = ClockType.ROS_TIME

# Topics whose publisher runs in this process (set by uam_runtime.process before it creates
# the nodes of a composed process): their raw inputs are fed in-process from the start.
_in_process_topics: dict[str, str] = {}


def set_in_process_topics(topics: dict[str, str]) -> None:
    """Announce the topics published in this process, before its nodes are created.

    :param topics: {topic: publishing node} of the nodes this process is about to create.
    """
    _in_process_topics.clear()
    _in_process_topics.update(topics)


def in_process_topics() -> dict[str, str]:
    """Return the topics published in this process.

    :return: {topic: publishing node} of this process's nodes when composed, else {}.
    """
    return dict(_in_process_topics)


def _depth_one(qos: QoSProfile) -> QoSProfile:
    # The DDS reader of an input fed in-process is never taken from: with the inputs' deep
    # history every message would cost its writer a copy into it (a publish to three such
    # readers: 31 us at depth 1000, 6 us at depth 1). History depth is not announced in
    # discovery, so from outside the endpoint is the same.
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=qos.reliability,
                      durability=qos.durability, deadline=qos.deadline,
                      lifespan=qos.lifespan, liveliness=qos.liveliness,
                      liveliness_lease_duration=qos.liveliness_lease_duration)


class Cached:
    """A boolean of the graph (is a reader matched?) asked at most every `period` s.

    The question costs about 3 us, asked for each of a tick's dozen publishes.

    :param ask: the question (a callable).
    :param period: the seconds between two questions.
    :param sticky: once true it stays true (a recorder does not leave during a run).
    """

    def __init__(self, ask, period: float, sticky: bool = False):
        self._ask, self._period, self._sticky = ask, period, sticky
        self.value, self._next = False, 0.0  # the last answer

    def __call__(self) -> bool:
        """Return the answer, asked again if the last is older than the period."""
        if self.value and self._sticky:
            return True
        now = time.monotonic()
        if now >= self._next:
            self.value = bool(self._ask())
            self._next = now + self._period
        return self.value

    def refresh(self) -> bool:
        """Ask now.

        :return: the answer.
        """
        self._next = 0.0
        return self()


def ros_time_setter(node) -> Callable[[int], None]:
    """``set_ns(ns)``: set the node's ROS time [ns] (its clock's ROS time override).

    What ``Clock.set_ros_time_override`` does, through the clock's handle, without building
    a Time (2 us instead of 9 us); the public call where this rclpy has no such handle.

    :param node: an rclpy Node.
    :return: the setter.
    """
    clock = node.get_clock()
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        handle, point = clock.handle, _rclpy.rcl_time_point_t
        handle.set_ros_time_override  # noqa: B018 - present in this rclpy?
    except (ImportError, AttributeError):
        from rclpy.clock import ClockType
        from rclpy.time import Time
        return lambda ns: clock.set_ros_time_override(
            Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))
    ros_time = _ROS_TIME

    def set_ns(ns: int) -> None:
        with handle:
            handle.set_ros_time_override(point(ns, ros_time))
    return set_ns


class UamNode(Node):
    """An rclpy Node whose raw inputs can be fed in-process.

    :param name: the node name (uam_runtime.interfaces: SIM, CLIK, QUAD, ARM).
    :param use_sim_time: run on /clock (every node but the plant, which publishes it).
    """

    def __init__(self, name: str, use_sim_time: bool):
        super().__init__(name, parameter_overrides=[Parameter('use_sim_time',
                                                              value=use_sim_time)])
        # (topic, callback, subscription) of every raw input, for uam_runtime.composition
        self.raw_inputs: list[tuple[str, Callable[[bytes], None], object]] = []
        self.tick_timer = None  # the sim-time timer of subscribe_ticks, if any
        self.tick_sync = None  # the TickSync of subscribe_ticks, if any
        self._fed_in_process: set[int] = set()  # ids of subscriptions fed by direct call
        # set by uam_runtime.composition: the record stream of a composed process
        self.record_stream = None
        self._listened: dict[int, Cached] = {}  # id(publisher) -> is a reader matched?
        # /clock read raw instead of by rclpy's TimeSource (None: the TimeSource reads it)
        self.clock_input = self._read_clock_raw() if use_sim_time else None

    def _read_clock_raw(self):
        """Replace the TimeSource's /clock subscription by a raw one with the same QoS.

        The TimeSource deserialises every /clock message into Python objects and builds a
        Time to set the clock (about 30 us a tick in each node); the raw reader reads the
        time from the bytes, sets the node's ROS time through the clock's handle, and hands
        it to the node's TickSync, which then computes a tick whose inputs came first (so
        no sim-time timer is needed). The TimeSource keeps this subscription as its own: a
        ``use_sim_time`` set to false destroys it as it would its own. Falls back to the
        TimeSource where this rclpy has no such subscription.

        :return: the raw /clock Subscription, or None.
        """
        source = getattr(self, '_time_source', None)
        old = getattr(source, '_clock_sub', None)
        if old is None:
            return None
        set_ns = ros_time_setter(self)
        qos = old.qos_profile

        def on_clock(data: bytes) -> None:
            if len(data) < 12 or data[0] != 0 or data[1] != 1:
                if self.tick_sync is not None:  # counted with the unreadable inputs
                    self.tick_sync.unreadable += 1
                return
            sec, nsec = _unpack_stamp(data, 4)
            ns = sec * 1_000_000_000 + nsec
            set_ns(ns)
            sync = self.tick_sync
            if sync is not None:
                sync.clock_ns = ns
                sync.poll()

        from rosgraph_msgs.msg import Clock
        self.destroy_subscription(old)
        source._clock_sub = sub = self.create_subscription(Clock, TOPIC_CLOCK, on_clock, qos,
                                                           raw=True)
        return sub

    def listened(self, publisher) -> bool:
        """Whether a message on `publisher` would reach anyone.

        Anyone: a matched reader, or a recorder reading this process's record stream. A
        node skips building the messages nobody takes (their serialisation is on the
        tick's critical path). Asked of the graph at most every 0.1 s: a reader that
        matches during a run gets the topic from then.

        :param publisher: one of the node's publishers.
        :return: True if a reader (or the record stream's recorder) would take it.
        """
        stream = self.record_stream
        if stream is not None and (stream.active.value or stream.active()):
            return True
        asked = self._listened.get(id(publisher))
        if asked is None:
            asked = self._listened[id(publisher)] = Cached(publisher.get_subscription_count,
                                                           0.1)
        return asked()

    def create_raw_input(self, msg_type, topic: str, callback: Callable[[bytes], None],
                         qos=QOS):
        """A raw subscription (the callback gets the serialized message as bytes).

        :param msg_type: the message class (what the topic carries).
        :param topic: the topic name.
        :param callback: called with the CDR bytes of each message.
        :param qos: the subscription's QoS profile.
        :return: the rclpy Subscription.
        """
        publisher = _in_process_topics.get(topic)
        in_process = publisher is not None and publisher != self.get_name()
        sub = self.create_subscription(msg_type, topic, callback,
                                       _depth_one(qos) if in_process else qos, raw=True)
        if in_process:
            self.feed_in_process(sub)
        self.raw_inputs.append((topic, callback, sub))
        return sub

    def feed_in_process(self, subscription) -> None:
        """Stop taking `subscription` from DDS: the process delivers its messages itself.

        Call before the node is added to an executor.

        :param subscription: one of the node's subscriptions.
        """
        self._fed_in_process.add(id(subscription))

    def all_subscriptions(self) -> list:
        """Return every subscription of the node, those fed in-process included.

        :return: the rclpy Subscriptions.
        """
        return list(super().subscriptions)

    @property
    def subscriptions(self):
        """The subscriptions an executor takes messages from: all but those fed in-process.

        :return: the rclpy Subscriptions.
        """
        return [s for s in super().subscriptions if id(s) not in self._fed_in_process]

    def subscribe_ticks(self, inputs: tuple, qos, per_ns: int, tc: float,
                        compute: Callable[[int, dict], None],
                        resend: Callable[[int], None] | None, record_timing: bool) -> TickSync:
        """Create a raw input per entry of `inputs`, feeding a TickSync.

        A tick whose inputs came before the clock is computed when the clock comes (the raw
        /clock reader polls the TickSync; with rclpy's TimeSource, a sim-time timer at the
        control rate does).

        :param inputs: ((input name, topic, message class), ...) of a tick, the first the
            one whose re-send means the plant re-sent the tick; the node's entry in
            uam_runtime.interfaces.INPUTS (the plant waits for those subscriptions before
            tick 0), checked here.
        :param qos: the inputs' QoS profile.
        :param per_ns: nanoseconds per tick.
        :param tc: seconds per tick (t_k = k tc).
        :param compute: ``compute(k, msgs)`` computes tick k from its inputs {name: bytes}.
            An exception from it ends the run as a NodeFailure naming this node and t_k.
        :param resend: ``resend(k)`` re-publishes the outputs of tick k (the plant re-sent).
        :param record_timing: keep the wall time of each computed tick (``sync.timing``).
        :return: the TickSync.
        :raises StartupError: `inputs` are not the node's entry in INPUTS.
        """
        node = self.get_name()
        context = self.context
        if tuple(inputs) != INPUTS.get(node):
            raise StartupError(f'{node}: its tick inputs {[i[1] for i in inputs]} are not '
                               f'those of uam_runtime.interfaces.INPUTS, which the plant '
                               f'waits for')

        def guarded(k: int, msgs: dict) -> None:
            try:
                compute(k, msgs)
            except NodeFailure:
                raise
            except Exception as exc:  # noqa: BLE001 - one line naming the node and the tick
                if not context.ok():  # shut down under it (SIGINT/SIGTERM): not its fault
                    raise KeyboardInterrupt from None
                raise NodeFailure(f'{node}: t={k * tc:.4f} s: {type(exc).__name__}: '
                                  f'{one_line(exc)}') from exc

        sync = TickSync(self.get_clock(), per_ns, [i[0] for i in inputs], guarded,
                        resend, record_timing=record_timing)
        for key, topic, msg_type in inputs:
            # (a partial, not a lambda: no Python frame between a publish and the TickSync)
            self.create_raw_input(msg_type, topic, functools.partial(sync.put, key), qos)
        if self.clock_input is None:  # the TimeSource sets the clock: poll on a timer
            self.tick_timer = self.create_timer(per_ns * 1e-9, sync.poll)
        self.tick_sync = sync
        return sync
