"""Before tick 0: the plant waits until every expected node is up and matched.

In real time it also waits until tick 0 is answered before its wall clock starts.

Part of the sim node (uam_sim_node.sim_node): the graph's start-up condition, apart from
the plant's tick logic.
"""

from __future__ import annotations

import time

from uam_runtime import interfaces
from uam_runtime.errors import NodeFailure
from uam_runtime.interfaces import ARM, CLIK, QUAD
from uam_runtime.record_stream import TOPIC_RECORD_STREAM
from uam_runtime.topics import (TOPICS, TOPIC_CMD_EFFORT, TOPIC_CMD_WRENCH, TOPIC_JOINTS,
                                TOPIC_ODOM, TOPIC_REF_BASE)

SIM = interfaces.SIM


def wait_for_peers(sim) -> None:
    """Return when every expected node is up with its endpoints matched to the plant's.

    :param sim: the SimNode (its ``expected_nodes`` parameter, endpoints and ``_spin``).
    :raises NodeFailure: after ``startup_timeout`` s, naming what is missing.
    :raises KeyboardInterrupt: on shutdown.
    """
    expected = list(sim.cfg.p['expected_nodes'])
    # our state topics -> the graph's nodes that subscribe to them (interfaces.INPUTS)
    graph_need = {TOPIC_ODOM: [], TOPIC_JOINTS: []}
    for node in expected:
        for topic in [i[1] for i in interfaces.INPUTS.get(node, ())]:
            if topic in graph_need:
                graph_need[topic].append(node)
    # Any other expected node (the recorder) subscribes to every topic of the graph, or
    # to this process's record stream (composed): this process must know its readers
    # before anything publishes (a composed graph starts at once; its nodes' first
    # publishes wait only for readers already known, and a recorder not yet known lost
    # the first 0.3 s of some topics).
    others = [node for node in expected if node not in interfaces.INPUTS]
    stream = sim.record_stream

    def needs(streamed):
        full = {topic: list(nodes) for topic, nodes in graph_need.items()}
        for node in others:
            for topic in ([TOPIC_RECORD_STREAM] if node in streamed else TOPICS):
                full.setdefault(topic, [])
                if node not in full[topic]:
                    full[topic].append(node)
        return full
    pubs = {TOPIC_CMD_WRENCH: [n for n in expected if n == QUAD],
            TOPIC_CMD_EFFORT: [n for n in expected if n == ARM],
            TOPIC_REF_BASE: [n for n in expected if n == CLIK]}
    deadline = time.monotonic() + sim.cfg.p['startup_timeout']
    say_at = time.monotonic() + 5.0  # then say once what it is waiting for
    while True:
        streamed = set()
        if stream is not None:
            streamed = {i.node_name for i in sim.get_subscriptions_info_by_topic(
                TOPIC_RECORD_STREAM)} & set(others)
        need = needs(streamed)
        missing: dict[str, list[str]] = {}
        for topic, nodes in need.items():
            have = {i.node_name for i in sim.get_subscriptions_info_by_topic(topic)}
            for n in nodes:
                if n not in have:
                    missing.setdefault(n, []).append(f'subscriber of {topic}')
        for topic, nodes in pubs.items():
            have = {i.node_name for i in sim.get_publishers_info_by_topic(topic)}
            for n in nodes:
                if n not in have:
                    missing.setdefault(n, []).append(f'publisher of {topic}')
        n = len(expected) - len(streamed)  # (a recorder of the stream takes no /clock)
        matched = (sim.pub_odom.get_subscription_count() >= len(need[TOPIC_ODOM])
                   and sim.pub_joints.get_subscription_count() >= len(need[TOPIC_JOINTS])
                   and sim.pub_clock.get_subscription_count() >= n
                   and sim.sub_wrench.get_publisher_count() >= (QUAD in expected)
                   and sim.sub_effort.get_publisher_count() >= (ARM in expected)
                   and (not streamed
                        or stream.publisher.get_subscription_count() >= len(streamed)))
        if not missing and matched:
            if stream is not None:
                stream.active.refresh()
            return
        if missing and say_at is not None and time.monotonic() > say_at:
            say_at = None
            sim.get_logger().warning(
                'waiting for ' + '; '.join(f'{node} ({", ".join(parts)})'
                                           for node, parts in missing.items())
                + f' (startup_timeout {sim.cfg.p["startup_timeout"]:g} s)')
        if time.monotonic() > deadline:
            alive = set(sim.get_node_names())
            what = '; '.join(
                f'{node} ({"not running" if node not in alive else ", ".join(parts)})'
                for node, parts in missing.items()) or 'endpoints not matched yet'
            raise NodeFailure(f'{SIM}: startup timeout after '
                              f'{sim.cfg.p["startup_timeout"]:g} s: missing {what}')
        sim._spin(0.02)


def wait_for_first_answer(sim, settle: float, wait_step: float) -> None:
    """Publish tick 0 and wait, re-sending, until both commands of tick 0 are in.

    A real-time run starts its wall clock only then: matched endpoints at the plant do not
    mean the CLIK -> controller links are matched too (in an isolated graph they can still
    be in discovery, and a wall clock started before flew 254 ticks on the failsafe once).
    Tick 0's answer is not a latency sample (it includes discovery): the latencies and the
    commands received are counted from the clock's start.

    :param sim: the SimNode (its commands, ``_publish_state``, ``_spin``, parameters).
    :param settle: the first-publish settle time [s] (uam_runtime.process), twice of it
        added to ``command_timeout``.
    :param wait_step: the longest single spin [s].
    :raises NodeFailure: no answer within ``command_timeout`` plus twice ``settle``,
        naming the silent node.
    :raises KeyboardInterrupt: on shutdown.
    """
    p = sim.cfg.p
    w, e = sim.wrench, sim.effort
    sim._publish_state(0)
    sent = last_send = sim.pub_wall[0]
    limit = p['command_timeout'] + 2 * settle
    while w.k < 0 or e.k < 0:
        now = time.monotonic()
        if now - sent > limit:
            raise NodeFailure(sim._timeout_message(0))
        if now - last_send > p['resend_period']:
            sim._publish_state(0, resend=True)
            last_send = now
            sim.resends += 1
        sim._spin(wait_step)
    sim.get_logger().info(f'tick 0 answered after {time.monotonic() - sent:.3f} s; '
                          'the wall clock starts')
    sim.latency.clear()
    w.received = e.received = 0
