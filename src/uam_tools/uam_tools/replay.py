"""`uam replay FILE`: republish a recorded run, in order, with its timing and /clock.

The recorded CDR bytes are published as they are (no deserialisation), each at its log
time (sim time) scaled by --rate on the wall clock. /clock is replayed from the file when it
was recorded, so nodes with use_sim_time follow the run; with --topics that leave /clock
out, a /clock is still published before each message time.
"""

from __future__ import annotations

import time

from . import bag
from .argtypes import non_negative
from .recorder_node import _msg_class


def replay(path, rate: float = 1.0, topics=None, wait: float = 2.0, log=None,
           view: tuple[str, int] | None = None) -> dict:
    """Publish the messages of `path` with their timing and /clock.

    A topic whose message type is not installed here (tf2_msgs/TFMessage where set-up could
    not build it) is left out of DDS with a warning, unless ``topics`` names it (an error).

    :param path: the bag.
    :param rate: sim seconds per wall second (> 0).
    :param topics: the topics to publish (None: all).
    :param wait: wall seconds at most to wait for every topic's subscribers before the
        first message.
    :param log: called with each line to say (None: silent).
    :param view: (host, port) of a live Foxglove view (uam_tools.view) that streams every
        chosen topic as it is replayed, those not installed too.
    :return: {topic: messages published}.
    :raises uam_tools.bag.BagError: for a bag that cannot be read, a bad rate, no messages,
        or a named topic whose type is not installed.
    """
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    if not rate > 0.0:
        raise bag.BagError(f'{path}: --rate must be > 0, got {rate}')
    report = bag.check(path)
    if report.message_count == 0:
        raise bag.BagError(f'{path}: no messages to replay'
                           + (f' ({report.error})' if report.error else ''))
    recover = not report.readable
    available = report.topics
    chosen = list(available) if not topics else list(topics)
    unknown = [t for t in chosen if t not in available]
    if unknown:
        raise bag.BagError(f'{path}: no topic {", ".join(unknown)} in the file '
                           f'(it has {", ".join(sorted(available))})')
    classes = {}
    for t in chosen:
        try:
            classes[t] = _msg_class(available[t])
        except (ImportError, AttributeError, ValueError):
            if topics:
                raise bag.BagError(f'{path}: {t}: message type {available[t]!r} is not '
                                   f'installed here') from None
            if log is not None:
                log(f'uam: warning: {path}: {t}: message type {available[t]} is not installed '
                    f'here: not published' + (' (streamed to the live view)' if view else ''))
    shown = None
    if view:
        from .view import LiveView
        shown = LiveView({t: available[t] for t in chosen}, view[0], view[1])
        if log is not None:
            log(f'uam replay: live view at {shown.url} (open {shown.app_url})')
    if recover and log is not None:
        log(f'uam: warning: {path}: {report.error or "incomplete file"}; replaying the '
            f'{report.message_count} messages recovered')
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE)
    # A topic recorded transient local (/tf_static, /robot_description) is offered so again:
    # tf2's static listener and RViz's robot model ask for it, and a volatile offer matches
    # no such reader.
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    recorded_qos = {}
    if not recover:
        recorded_qos = {t: d.get('qos') or [] for t, d in bag.info(path)['topics'].items()}

    def offered(topic):
        profiles = recorded_qos.get(topic) or [{}]
        durable = any(isinstance(q, dict) and q.get('durability') == 'transient_local'
                      for q in profiles)
        return latched if durable else qos
    # rclpy's own handlers would shut the context down under us on Ctrl-C (and make the
    # shutdown below fail); KeyboardInterrupt from the caller's handler ends the replay,
    # also in the middle of a long wait for the next message.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node('uam_replay')
        pubs = {t: node.create_publisher(classes[t], t, offered(t)) for t in chosen
                if t in classes}
        own_clock = None if '/clock' in chosen else node.create_publisher(Clock, '/clock', qos)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and not all(p.get_subscription_count() for p in
                                                      pubs.values()):
            rclpy.spin_once(node, timeout_sec=0.02)
        counts = {t: 0 for t in pubs}
        start_wall, start_sim = time.monotonic(), None
        last_clock = None
        for topic, _, log_ns, data in bag.read_messages(path, chosen, recover=recover):
            if start_sim is None:
                start_sim = log_ns
            due = start_wall + (log_ns - start_sim) * 1e-9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if own_clock is not None and log_ns != last_clock:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(log_ns, 1_000_000_000)
                own_clock.publish(msg)
                last_clock = log_ns
            pub = pubs.get(topic)
            if pub is not None:
                pub.publish(data)  # serialized bytes go out as they are
                counts[topic] += 1
            if shown is not None:
                shown.log(topic, data, log_ns)
        time.sleep(0.2)  # let reliable delivery finish before the publishers go away
        return counts
    finally:
        if shown is not None:
            shown.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def add_arguments(sp) -> None:
    """Add the options of `uam replay` to the argparse (sub)parser ``sp``.

    :param sp: the parser of `uam replay`.
    """
    from .run_commands import REPLAY_RATE
    sp.add_argument('file')
    sp.add_argument('--rate', type=REPLAY_RATE, default=1.0,
                    help='playback speed, sim seconds per wall second (1 = real time)')
    sp.add_argument('--topics', nargs='+', help='only these topics')
    sp.add_argument('--wait', type=non_negative, default=2.0,
                    help='seconds to wait for subscribers before starting')
    from .argtypes import tcp_port
    sp.add_argument('--view', action='store_true',
                    help='a live Foxglove view of the replay (prints the URL to open)')
    sp.add_argument('--view-port', type=tcp_port, default=8765, metavar='P',
                    help='the live view\'s port (default 8765; 0: any free)')
    sp.add_argument('--view-host', default='127.0.0.1', metavar='H',
                    help='the interface the live view listens on (default 127.0.0.1 only)')
