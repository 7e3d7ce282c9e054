"""Recorder node: every topic of the graph into one MCAP file in the rosbag2 layout.

Subscriptions are raw (the CDR bytes as they came off the wire, what `ros2 bag record`
stores), reliable and keep-all, so in lockstep nothing is dropped. Log times are sim time:
every message of the graph starts with a header stamp or, for /clock, the time itself, so
the first 8 bytes after the CDR encapsulation are the tick time t_k.

    recorder --ros-args -p output:=run.mcap -p metadata_file:=meta.json

With ``-p stream:=true`` it reads the record stream of a composed process instead
(uam_runtime.record_stream: the messages of every topic in batches, in publish order) and
writes each message to its own topic, as if it had come on that topic.

SIGINT or SIGTERM finalises the file (summary, rosbag2 metadata); after SIGKILL everything
up to the last written chunk is still readable (`uam bag check`). A `counts` line with the
messages per topic is printed on exit.
"""

from __future__ import annotations

import json
import signal
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from uam_runtime.cdr import stamp_ns
from uam_runtime.record_stream import (STREAM_TOPICS, STREAM_TYPE, TOPIC_RECORD_STREAM,
                                       StreamError, unpack)
from uam_runtime.visual import VISUAL_TOPICS
from uam_runtime.topics import TOPICS

from .bag import BagError, BagWriter
from .results import bag_status
from .view import ViewError


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


GATED_LAST = ('/uam/odom', '/uam/joint_states')
GATE_SETTLE = 0.5  # s
POLL_REST = 0.0005  # s between two passes that found nothing (a reader per topic)
# reading a composed process's record stream, a batch came every ~5 ticks when this was
# measured (16 KiB batches; about 28 ticks since, uam_runtime.record_stream): 2 ms rests
# woke the recorder a quarter as often, and a recorded composed run went 10-15% faster with
# them (10 s runs alternated with 0.5 ms ones, 4 pairs, 2026-12-17; the writers' deep
# histories hold what comes meanwhile)
POLL_REST_STREAM = 0.002
# s at most, after a stop, to write what the readers still hold: `uam run` stops the graph
# first, so this is the recorder's backlog; a signal during a run ends it within this
FINAL_DRAIN_CAP = 2.0
TOPIC_PARAMETER_EVENTS = '/parameter_events'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'
PARAMETER_EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                  reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.VOLATILE)
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE, depth=0)


class Recorder(Node):
    """The recorder node: every topic of the graph into one MCAP bag."""

    def __init__(self):
        super().__init__('recorder')
        self.declare_parameter('output', 'run.mcap')
        self.declare_parameter('metadata_file', '')
        self.declare_parameter('chunk_size', 262144)
        # where `uam run` writes, before it stops the recorder, what the graph published and
        # what went wrong ({"published": {topic: n}, "problems": [...]}): the bag's
        # `uam_run_status` metadata says complete or not, and why
        self.status_file = self.declare_parameter('status_file', '').value
        self.stream = bool(self.declare_parameter('stream', False).value)
        path = self.get_parameter('output').value
        meta_file = self.get_parameter('metadata_file').value
        try:
            meta = json.loads(open(meta_file).read()) if meta_file else {}
        except (OSError, json.JSONDecodeError) as exc:
            raise BagError(f'recorder: metadata_file {meta_file}: {exc}') from None
        meta = {str(k): (v if isinstance(v, str) else json.dumps(v)) for k, v in meta.items()}
        self.writer = BagWriter(path, overwrite=True, chunk_size=int(
            self.get_parameter('chunk_size').value), metadata={'uam_run': meta}, engine='rust')
        self._write = self.writer.write
        self.view = None
        port = int(self.declare_parameter('view_port', -1).value)
        if port >= 0:  # a live view of what is recorded (uam run --view)
            from .view import LiveView
            topics = dict(TOPICS)
            topics[TOPIC_PARAMETER_EVENTS] = PARAMETER_EVENT_TYPE
            topics.update({t: m for t, (m, _) in VISUAL_TOPICS.items() if t in STREAM_TOPICS})
            self.view = LiveView(topics, str(self.declare_parameter('view_host',
                                                                    '127.0.0.1').value), port)
            write, log = self.writer.write, self.view.log

            def write_and_show(topic, data, log_time, publish_time):
                write(topic, data, log_time, publish_time)
                log(topic, data, log_time)
            self._write = write_and_show
            print(f'recorder: live view at {self.view.url} (open {self.view.app_url})',
                  flush=True)
        self.subs = {}
        self._handlers = {}
        self.received = 0
        self.unreadable: dict[str, int] = {}
        # gate: ["topic=n", ...]. The state topics are subscribed only once every gated topic
        # has n publishers matched: the sim waits for the recorder's state subscriptions
        # before tick 0, so no publisher's first messages can go out before the recorder
        # sees it (DDS discovery is not instantaneous).
        self.gate = {}
        self._matched_at = None
        for item in self.declare_parameter('gate', ['']).value:
            if item:
                topic, _, n = item.partition('=')
                self.gate[topic] = int(n or 1)
        for topic, msgtype in TOPICS.items():
            self.writer.add_topic(topic, msgtype)
            if not (self.gate and topic in GATED_LAST) and not self.stream:
                self._subscribe(topic)
        # Live parameter changes (and every node's declarations), as ROS 2 publishes them:
        # the bag then holds the parameters as they flew. Filed at the sim time the
        # recorder has reached (their own stamps are wall time on the plant's events).
        self.writer.add_topic(TOPIC_PARAMETER_EVENTS, PARAMETER_EVENT_TYPE)
        self._sim_ns = 0
        self.subs[TOPIC_PARAMETER_EVENTS] = self.create_subscription(
            _msg_class(PARAMETER_EVENT_TYPE), TOPIC_PARAMETER_EVENTS, self._on_parameter_event,
            PARAMETER_EVENTS_QOS, raw=True)
        self._handlers[TOPIC_PARAMETER_EVENTS] = self._on_parameter_event
        if self.stream:  # one reader, the batches of every topic; no gate needed: the
            # sim waits until the stream's writer has matched it
            self._handlers[TOPIC_RECORD_STREAM] = self._on_batch
            self.subs[TOPIC_RECORD_STREAM] = self.create_subscription(
                _msg_class(STREAM_TYPE), TOPIC_RECORD_STREAM, self._on_batch, RECORD_QOS,
                raw=True)
            self._stream_handlers = {t: self._callback(t) for t in TOPICS}
            for topic, (msgtype, qos) in VISUAL_TOPICS.items():  # only the stream has them
                if topic in STREAM_TOPICS and topic not in TOPICS:
                    self.writer.add_topic(topic, msgtype, qos)
                    # (no header stamp first: filed at the tick the stream has reached,
                    # which is theirs, as the plant adds them right after its state)
                    self._stream_handlers[topic] = self._at_sim_time(topic)

    def _subscribe(self, topic):
        self._handlers[topic] = self._callback(topic)
        self.subs[topic] = self.create_subscription(
            _msg_class(TOPICS[topic]), topic, self._handlers[topic], RECORD_QOS, raw=True)

    def _on_batch(self, data: bytes) -> None:
        handlers = self._stream_handlers
        try:
            for topic, message in unpack(data):
                handlers[topic](message)
        except StreamError as exc:  # the rest of this batch is lost: said, and counted
            self.unreadable[TOPIC_RECORD_STREAM] = self.unreadable.get(TOPIC_RECORD_STREAM,
                                                                       0) + 1
            print(f'recorder: {exc}', file=sys.stderr, flush=True)

    def open_gate(self) -> bool:
        """True once every topic is subscribed (after the gate's publishers matched)."""
        if self.stream or all(t in self.subs for t in TOPICS):
            return True
        if not all(self.subs[t].get_publisher_count() >= n for t, n in self.gate.items()):
            self._matched_at = None
            return False
        # Matched here does not mean matched at the writers (discovery is not symmetric):
        # give them a moment to see this reader too before the sim may start.
        now = time.monotonic()
        self._matched_at = self._matched_at or now
        if now - self._matched_at < GATE_SETTLE:
            return False
        for topic in GATED_LAST:
            self._subscribe(topic)
        print('recorder: all publishers matched', flush=True)
        return True

    def _callback(self, topic):
        write = self._write

        def on_message(data: bytes) -> None:
            try:
                t = stamp_ns(data)  # sim time, read from the CDR bytes without deserialising
            except ValueError as exc:  # no stamp to file it under: skipped, said once
                if topic not in self.unreadable:
                    print(f'recorder: {topic}: skipping a message: {exc}', file=sys.stderr,
                          flush=True)
                self.unreadable[topic] = self.unreadable.get(topic, 0) + 1
                return
            write(topic, data, t, t)
            self.received += 1
            if t > self._sim_ns:
                self._sim_ns = t
        return on_message

    def _on_parameter_event(self, data: bytes) -> None:
        self._write(TOPIC_PARAMETER_EVENTS, data, self._sim_ns, self._sim_ns)

    def _at_sim_time(self, topic: str):
        def on_message(data) -> None:
            self._write(topic, data, self._sim_ns, self._sim_ns)
        return on_message

    def drain(self) -> int:
        """Take every message waiting on every subscription.

        No executor: a take and a write per message, about a third of an executor event's
        cost.

        :return: how many messages were taken.
        """
        taken = 0
        for topic, sub in self.subs.items():
            on_message = self._handlers[topic]
            take = sub.handle.take_message
            with sub.handle:
                while True:
                    got = take(sub.msg_type, True)
                    if got is None:
                        break
                    on_message(got[0])
                    taken += 1
        return taken

    def run_status(self) -> dict | None:
        """The ``uam_run_status`` metadata of the bag (None without a status_file)."""
        if not self.status_file:
            return None
        return bag_status(self.status_file, self.writer.counts(), self.unreadable)

    def close(self) -> dict:
        """Finish the bag.

        Returns the messages per graph topic (what the run compares with what was
        published; /parameter_events is extra). The live view is stopped after, by
        :meth:`close_view` (a client that stopped reading can hold its server's stop).
        """
        status = self.run_status()
        if status is not None:
            self.writer.add_metadata('uam_run_status', status)
        self.writer.close()
        return {t: n for t, n in self.writer.counts().items() if t in TOPICS}

    def close_view(self) -> None:
        """Stop the live view's server, if any (after the bag is finished and counted)."""
        if self.view is not None:
            view, self.view = self.view, None
            view.close()


def _background() -> None:
    """SCHED_IDLE: the recorder runs only on a core the graph leaves idle.

    In lockstep the graph is a serial chain, so a core is idle most of the time; the writers' deep
    reliable histories (uam_runtime.interfaces.DEPTH) hold what the recorder has not taken yet.
    UAM_RECORDER_SCHED=normal turns this off (`uam run` does when the recorder has a core of its
    own, UAM_CPUS).
    """
    import os

    from uam_runtime.executor import pin_cpus
    pin_cpus()
    if os.environ.get('UAM_RECORDER_SCHED', 'idle').strip().lower() == 'idle':
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except (AttributeError, OSError):
            pass


def main(argv=None) -> int:
    """Run the recorder node (``ros2 run``-style entry point).

    :param argv: the arguments (default: sys.argv).
    :return: the exit status.
    """
    _background()
    rclpy.init(args=argv)
    node = None
    stop = {'now': False}

    def on_signal(signum, frame):  # finish the file on SIGINT and SIGTERM alike
        stop['now'] = True
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    executor = None
    try:
        node = Recorder()
        # The nodes' executor (rclpy's EventsExecutor): a fraction of the default
        # executor's cost per message, which matters at ~13 messages per tick.
        from uam_runtime.executor import make_executor
        executor = make_executor()
        executor.add_node(node)
        print('recorder: ready', flush=True)
        # Until every publisher is matched, on the executor (the gate's state topics are
        # subscribed late); then without it: a loop of takes, resting 0.5 ms when nothing
        # waits. The writers' deep histories hold what comes meanwhile.
        while not stop['now'] and rclpy.ok() and not node.open_gate():
            executor.spin_once(timeout_sec=0.01)
        executor.remove_node(node)
        executor = None
        rest = POLL_REST_STREAM if node.stream else POLL_REST
        while not stop['now'] and rclpy.ok():
            if not node.drain():
                time.sleep(rest)
        # Drain what is already here: until 0.2 s pass with no message. `uam run` stops the
        # graph first, so the readers hold what the recorder is behind by (messages already
        # acknowledged to their writers); a graph still running would keep it going, hence
        # the cap.
        idle, until = 0.0, time.monotonic() + FINAL_DRAIN_CAP
        while idle < 0.2 and time.monotonic() < until:
            if node.drain():
                idle = 0.0
            else:
                time.sleep(0.01)
                idle += 0.01
        counts = node.close()
        print('recorder: counts ' + json.dumps(counts), flush=True)
        node.close_view()
        return 0
    except (BagError, ViewError) as exc:
        from uam_core import debug  # (the finally below still shuts down)
        debug.reraise(exc)
        print(f'recorder: error: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if executor is not None and node is not None:
            executor.remove_node(node)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == '__main__':
    sys.exit(main())
