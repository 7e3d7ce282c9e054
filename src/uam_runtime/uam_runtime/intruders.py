"""Foreign publishers on the graph's topics: who else publishes what the graph publishes.

Fast DDS in these wheels is built without DDS Security, so SROS2 cannot keep a stranger on
the run's domain from publishing on /uam/cmd/wrench. What the graph does instead:

- composed (the default), the nodes take their inputs from each other by direct call and
  never from DDS, and the recorder reads the container's record stream: a foreign message
  reaches neither the flight nor the bag;
- isolated, rclpy 7.1.5 hands a subscription no publisher id with a message (the
  EventsExecutor refuses callbacks that take message info, and ``take_message``'s info has
  no ``publisher_gid``), so a foreign message on an input topic cannot be told from the
  graph's: the run is reported as degraded.

Either way :class:`PublisherWatch` names every foreign publisher (node name and topic):
a publisher whose node is not the topic's publisher in uam_runtime.interfaces.OUTPUTS,
or a second publisher under the name of the topic's node (an impostor: the first one seen
is taken as the node's own, so a start-up check before tick 0 makes that the real one).
"""

from __future__ import annotations

import time

from .interfaces import OUTPUTS

WATCH_PERIOD = 0.5  # s between two looks at the graph's publishers during a run


def _gid(info) -> bytes:
    return bytes(info.endpoint_gid)


def _name(info) -> str:
    ns = info.node_namespace.rstrip('/')
    return f'{ns}/{info.node_name}' if ns else info.node_name


class PublisherWatch:
    """The publishers of the graph's topics, against the ones the graph expects.

    :param node: the node that asks (any node of the run's domain).
    :param topics: the topics to watch (default: every topic some node of OUTPUTS publishes).
    """

    def __init__(self, node, topics=None):
        self._node = node
        expected: dict[str, set[str]] = {}
        for name, outputs in OUTPUTS.items():
            for topic in outputs:
                expected.setdefault(topic, set()).add(name)
        self._expected = {t: expected.get(t, set()) for t in (topics or expected)}
        # topic -> {expected node name: its publisher's GID}: a second publisher under the
        # same name is an impostor; one seen late (discovery) is taken as the node's own
        self._known: dict[str, dict[str, bytes]] = {}
        self.foreign: dict[str, set[str]] = {}  # topic -> names of the foreign publishers
        self._next = 0.0

    def start(self) -> None:
        """Take the graph's publishers as they are now (before tick 0) as its own."""
        for topic in self._expected:
            self._known[topic] = {}
        self.check()

    def check(self) -> dict[str, set[str]]:
        """Look now; returns (and keeps) {topic: foreign publisher names} seen so far.

        :return: {topic: the foreign publishers' names} seen so far.
        """
        for topic, names in self._expected.items():
            known = self._known.setdefault(topic, {})
            for info in self._node.get_publishers_info_by_topic(topic):
                name, gid = info.node_name, _gid(info)
                if name in names and known.setdefault(name, gid) == gid:
                    continue  # the graph's own
                self.foreign.setdefault(topic, set()).add(_name(info))
        self._next = time.monotonic() + WATCH_PERIOD
        return self.foreign

    def poll(self) -> None:
        """:meth:`check` at most every WATCH_PERIOD seconds (call it as often as you like)."""
        if time.monotonic() >= self._next:
            self.check()

    def report(self) -> dict[str, list[str]]:
        """{topic: sorted foreign publisher names}, for JSON.

        :return: {topic: the sorted names}.
        """
        return {topic: sorted(names) for topic, names in sorted(self.foreign.items())}
