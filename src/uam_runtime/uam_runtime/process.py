"""The entry point of every node executable and of the container: start, run, clean up.

:func:`run_nodes` hosts one or more nodes in this process on one executor: a single node
(``sim_node``, ``clik_node``, ...: one process per node) or several (``uam_container``, with
:func:`uam_runtime.composition.compose` between them). The node that drives time (the
plant: it has ``drive(executor)``) runs the loop; without it the process spins until
shutdown. Every error a user can cause is one line on stderr: exit 2 at start-up, 1 when a
node fails during the run (the line names the node). UAM_DEBUG=1 (or its synonym
UAM_TRACEBACK=1) adds the traceback (uam_core.debug).
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
import traceback
from typing import Callable, Sequence

from uam_core import debug

from .composition import compose, in_process_topics
from .errors import NodeFailure, StartupError, one_line
from .executor import make_executor, set_scheduling, spin_until_shutdown
from .node import set_in_process_topics
from .record_stream import TOPIC_RECORD_STREAM
from .visual import TOPIC_ROBOT_DESCRIPTION


def _traceback(exc: BaseException) -> None:
    """Print the traceback of ``exc`` on stderr if UAM_DEBUG (or UAM_TRACEBACK) asks."""
    if debug.requested():
        traceback.print_exception(exc, file=sys.stderr)


def main(node_factory: Callable[[], object], args=None) -> int:
    """One node in this process (what ``ros2 run <package> <node>`` starts).

    :param node_factory: the node class (it reads its parameters from the context's args).
    :param args: command-line arguments for ``rclpy.init`` (None: sys.argv).
    :return: the process exit code (0 done, 1 the node failed, 2 it could not start).
    """
    return run_nodes([node_factory], args, label=getattr(node_factory, 'node_name', 'node'))


def run_nodes(factories: Sequence[Callable[[], object]], args=None, label: str = 'node') -> int:
    """Create the nodes, compose them, run until done or shutdown, write their files.

    A developer's view of where the time goes: with UAM_PROFILE=PREFIX the process runs
    under cProfile and writes PREFIX.<label>.prof (pstats; the main thread only).

    :param factories: the node classes to host, in order.
    :param args: command-line arguments for ``rclpy.init``.
    :param label: the process's name in messages that belong to no node.
    :return: the process exit code (0 done, 1 a node failed, 2 a node could not start).
    """
    profile = os.environ.get('UAM_PROFILE', '').strip()
    if not profile:
        return _run_nodes(factories, args, label)
    import cProfile
    profiler = cProfile.Profile()
    try:
        return profiler.runcall(_run_nodes, factories, args, label)
    finally:
        profiler.dump_stats(f'{profile}.{label}.prof')


def _run_nodes(factories, args, label: str) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    set_scheduling()
    bad = check_params_files(sys.argv if args is None else args)
    if bad:
        print(bad, file=sys.stderr, flush=True)
        return 2
    try:
        rclpy.init(args=args)
    except Exception as exc:  # bad --ros-args, unreadable params file
        _traceback(exc)
        print(one_line(exc), file=sys.stderr)
        return 2
    nodes: list = []
    if len(factories) > 1:
        set_in_process_topics(in_process_topics(getattr(f, 'node_name', None)
                                                for f in factories))
    try:
        for factory in factories:
            nodes.append(factory())
        executor = make_executor()
    except Exception as exc:  # noqa: BLE001 - one line, no traceback, at start-up
        _traceback(exc)
        if isinstance(exc, StartupError):
            print(str(exc), file=sys.stderr, flush=True)
        else:
            name = getattr(factories[len(nodes)], 'node_name', label) \
                if len(nodes) < len(factories) else label
            print(f'{name}: cannot start: {one_line(exc)}', file=sys.stderr, flush=True)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    composition = None
    if len(nodes) > 1:
        waits = {id(node): first_publish_wait(node) for node in nodes}
        composition = compose(nodes, lambda node, pub: waits[id(node)](pub))
    for node in nodes:
        executor.add_node(node)
    # Objects made at start-up (models, messages, modules) never become garbage: keep the
    # cyclic collector off them, and let it run less often during the loop.
    gc.collect()
    gc.freeze()
    gc.set_threshold(20000, 50, 50)
    if composition is None:
        counts = {node.get_name(): count_publishes(node) for node in nodes}
        published = counts.get
    else:
        published = composition.published  # (its publishes count themselves)
    drivers = [node for node in nodes if hasattr(node, 'drive')]
    rc = 0
    interrupted = False
    try:
        if drivers:
            drivers[0].drive(executor if composition is None else composition.executor(executor))
        else:
            spin_until_shutdown(executor, nodes[0].context)
    except (KeyboardInterrupt, ExternalShutdownException):
        interrupted = True
    except NodeFailure as exc:
        _traceback(exc)
        print(str(exc), file=sys.stderr, flush=True)
        rc = 1
    except Exception as exc:  # noqa: BLE001 - a bug: still one line, and the files written
        _traceback(exc)
        print(f'{label}: {type(exc).__name__}: {one_line(exc)}', file=sys.stderr, flush=True)
        rc = 1
    finally:
        for node in nodes:
            name = node.get_name()
            try:
                if hasattr(node, 'finish'):
                    node.finish()
            except Exception as exc:  # noqa: BLE001 - the other nodes still write theirs
                # printed, not re-raised: the other nodes' files come first
                _traceback(exc)
                print(f'{name}: cannot write its files: {one_line(exc)}', file=sys.stderr,
                      flush=True)
                rc = rc or 1
            # What this node sent, for the recorder's nothing-lost check (`uam run --record`).
            print(f'{name}: published {json.dumps(published(name))}', file=sys.stderr,
                  flush=True)
        if composition is not None:
            try:
                composition.close()  # what is still queued for DDS goes out first
            except NodeFailure as exc:
                if not interrupted:  # (after a shutdown the context refuses publishes)
                    print(str(exc), file=sys.stderr, flush=True)
                    rc = rc or 1
        if not interrupted and rc == 0:  # (a failed run's readers may be the culprits)
            _await_acknowledgements(nodes)
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


def check_params_files(argv) -> str:
    """Return '' if every ``--params-file`` of `argv` is whole, else the one-line error.

    Whole: readable, UTF-8, YAML, no key given twice, sections `/**` or a node of the
    graph (uam_core.params.read_yaml_params). rcl would say less, or not notice at all.

    :param argv: the process's command line.
    :return: '' or the one-line error.
    """
    from uam_core import params as uam_params

    argv = list(argv)
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            try:
                uam_params.read_yaml_params(argv[i + 1])
            except uam_params.ParamError as exc:
                return str(exc)
    return ''


def _ack_budget() -> float:
    """Seconds to wait for the readers' acknowledgements: UAM_ACK_BUDGET, default 30."""
    try:
        value = float(os.environ.get('UAM_ACK_BUDGET', '30'))
    except ValueError:
        return 30.0
    return value if 0.0 <= value <= 3600.0 else 30.0


def _await_acknowledgements(nodes, budget: float | None = None) -> None:
    """Wait until every reliable reader has acknowledged the nodes' messages.

    Before the nodes go, at most `budget` seconds in all: a writer that goes away takes
    what it has not delivered yet with it (a composed run's recorder was 1-2 s behind at
    the end). Says which topics were still unacknowledged.
    """
    from rclpy.duration import Duration

    budget = _ack_budget() if budget is None else budget
    deadline = time.monotonic() + budget
    late = []
    for node in nodes:
        for pub in node.publishers:
            left = max(0.0, deadline - time.monotonic())
            try:
                if not pub.wait_for_all_acked(Duration(seconds=left)):
                    late.append(pub.topic_name)
            except Exception:  # noqa: BLE001 - a publisher already gone has nothing to wait for
                continue
    if late:
        print(f'{nodes[0].get_name()}: not acknowledged by every reader within {budget:g} s: '
              f'{", ".join(sorted(set(late)))}', file=sys.stderr, flush=True)


# s a node's first publish on a topic may wait for its subscribers to be matched
FIRST_PUBLISH_SETTLE = 2.0


def first_publish_wait(node, settle: float = FIRST_PUBLISH_SETTLE):
    """Return ``wait(publisher)``, called before a publisher's first message.

    It waits until every subscriber that discovery has shown this node is matched to the
    publisher, at most `settle` s for the whole node however many publishers it has.
    Discovery is not symmetric, and a reader known here but not yet matched by the writer
    would miss the first messages of a volatile topic (the recorder did, by 1-4 ticks,
    before this wait).

    :param node: the publishers' node.
    :param settle: the node's budget [s], counted from its first publish.
    :return: the wait function.
    """
    deadline = []  # one settle budget for the whole node, set at its first publish

    def wait(pub) -> None:
        if not deadline:
            deadline.append(time.monotonic() + settle)
        topic = pub.topic_name
        while (pub.get_subscription_count() < node.count_subscribers(topic)
               and time.monotonic() < deadline[0]):
            time.sleep(0.002)
    return wait


def count_publishes(node, settle: float = FIRST_PUBLISH_SETTLE) -> dict[str, int]:
    """Count every publish of the node's publishers, per topic.

    Each publisher's first message goes after :func:`first_publish_wait`.

    :param node: the node (one process per node; a composed process's publishes count
        themselves: uam_runtime.composition).
    :param settle: the node's budget for the first-publish wait [s].
    :return: {topic: messages published}, updated as they go.
    """
    counts: dict[str, int] = {}
    wait = first_publish_wait(node, settle)
    for pub in list(node.publishers):
        topic = pub.topic_name
        if topic in ('/rosout', '/parameter_events', TOPIC_RECORD_STREAM,
                     TOPIC_ROBOT_DESCRIPTION):
            continue  # rclpy's own; the record stream carries the counted messages; the
            # description goes out once, at the sim node's construction (transient local)
        counts.setdefault(topic, 0)

        def counted(msg, _publish=pub.publish, _topic=topic, _pub=pub):
            if counts[_topic] == 0:
                wait(_pub)
            _publish(msg)
            counts[_topic] += 1
        pub.publish = counted
    return counts
