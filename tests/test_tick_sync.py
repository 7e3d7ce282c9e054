"""Tests of TickSync (uam_runtime.ticks) with a clock object standing in for DDS.

TickSync (uam_runtime.ticks): a tick is computed once, in order, when its inputs and the
clock are in; what it does not compute is counted. No DDS: a clock object stands in.
"""

from __future__ import annotations

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_runtime import ticks, wire  # noqa: E402

PER_NS = ticks.period_ns(500.0)


class _Clock:
    """What TickSync reads of a node's clock: now().nanoseconds."""

    def __init__(self):
        self.nanoseconds = 0

    def now(self):
        return self


def _stamped(k: int, offset_ns: int = 0) -> bytes:
    return wire.Wire().clock(k * PER_NS + offset_ns)  # any message with a stamp will do


def _sync(resend=None):
    clock, done = _Clock(), []
    sync = ticks.TickSync(clock, PER_NS, ('odom', 'joints'),
                          lambda k, msgs: done.append((k, sorted(msgs))), resend)
    return sync, clock, done


def test_tick_waits_for_all_inputs_and_the_clock():
    sync, clock, done = _sync()
    sync.put('odom', _stamped(3))
    assert done == []  # joints missing
    sync.put('joints', _stamped(3))
    assert done == []  # the clock is still at 0
    clock.nanoseconds = 3 * PER_NS
    sync.poll()  # the node's timer
    assert done == [(3, ['joints', 'odom'])]
    sync.poll()
    assert len(done) == 1  # once only
    assert sync.counts(0) == {'dropped_ticks': 0, 'off_grid': 0, 'malformed': 0}


def test_overtaken_and_off_grid_inputs_are_counted():
    sync, clock, done = _sync()
    clock.nanoseconds = 10 * PER_NS
    sync.put('odom', _stamped(4))  # tick 4 never completes...
    sync.put('odom', _stamped(5))
    sync.put('joints', _stamped(5))  # ...tick 5 does: 4 is dropped
    assert done == [(5, ['joints', 'odom'])]
    sync.put('joints', _stamped(6, offset_ns=1))  # not a tick of this rate
    sync.put('joints', b'\x00\x01')  # unreadable: malformed
    sync.put('joints', _stamped(4))  # older than what was computed: ignored
    assert sync.counts(0) == {'dropped_ticks': 1, 'off_grid': 1, 'malformed': 1}
    assert sync.counts(2)['malformed'] == 3  # with the node's own decoding failures


def test_a_resent_tick_is_answered_once():
    resent = []
    sync, clock, done = _sync(resend=resent.append)
    clock.nanoseconds = PER_NS
    sync.put('odom', _stamped(1))
    sync.put('joints', _stamped(1))
    sync.put('odom', _stamped(1))  # the plant re-sends tick 1: both inputs come again
    sync.put('joints', _stamped(1))
    assert done == [(1, ['joints', 'odom'])] and resent == [1]
