"""The executor every process of the graph uses, and how callback-driven nodes spin.

rclpy 7.1.5's EventsExecutor (C++; a fraction of the default executor's per-message cost)
by default, SingleThreadedExecutor with UAM_EXECUTOR=single. Its known faults on these
wheels, and how this module keeps clear of them:

* ``spin()`` busy-waits a core with no traffic at all and does not return on shutdown:
  processes call ``spin_once`` in a loop (it blocks, and shutdown wakes it).
* a segfault when entities with event callbacks are destroyed (ros2/rclpy#1644) and a
  deadlock with Fast DDS when QoS event callbacks are used (ros2/rmw_fastrtps#890): no
  node of the graph registers QoS event callbacks, and nodes are removed from the executor
  before they are destroyed.
"""

from __future__ import annotations

import os

from .errors import StartupError


def make_executor():
    """A new executor of the kind UAM_EXECUTOR names (events, the default, or single).

    :raises StartupError: for any other UAM_EXECUTOR value.
    """
    kind = os.environ.get('UAM_EXECUTOR', 'events').strip().lower()
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    if kind != 'single':
        raise StartupError(f'UAM_EXECUTOR={kind!r}: expected events or single')
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def spin_until_shutdown(executor, context) -> None:
    """Spin callback-driven nodes until the context shuts down (SIGINT/SIGTERM).

    :param executor: the executor the nodes were added to.
    :param context: their rclpy context.
    :raises: whatever a callback raises (a NodeFailure names its node).
    """
    while context.ok():
        executor.spin_once(timeout_sec=0.5)


def set_scheduling() -> None:
    """UAM_SCHED=batch (what `uam run` sets): SCHED_BATCH for this process and the threads
    it starts. A node woken by a message then does not preempt the one that is publishing,
    which on two cores shortens the four-process lockstep tick by a third (but a woken
    node then also waits for any other task on its core to use up its slice).
    """
    if os.environ.get('UAM_SCHED', '').strip().lower() == 'batch':
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except (AttributeError, OSError):
            pass
    pin_cpus()


def pin_cpus() -> None:
    """UAM_CPUS=0,1: pin this process (and the DDS threads it starts) to these cores (what
    `uam run` does in composed mode: the nodes on one core, the recorder on another)."""
    cpus = os.environ.get('UAM_CPUS', '').strip()
    if cpus:
        try:
            os.sched_setaffinity(0, {int(c) for c in cpus.split(',')})
        except (ValueError, OSError):
            pass
