"""The executor every process of the graph uses, and how callback-driven nodes spin.

rclpy 7.1.5's EventsExecutor (C++; a fraction of the default executor's per-message cost)
by default, SingleThreadedExecutor with UAM_EXECUTOR=single. Its known faults on these
wheels, and how this module keeps clear of them:

* ``spin()`` busy-waits a core with no traffic at all and does not return on shutdown:
  processes call ``spin_until_future_complete`` on a future that never completes, with a
  timeout, in a loop (it blocks, runs every callback that comes meanwhile, and returns at
  the timeout to look at the context; the sim node, which drives the ticks, spins once
  at a time).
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

    :return: the executor (rclpy EventsExecutor or SingleThreadedExecutor).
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
    from rclpy.task import Future

    # A future that never completes: the executor then runs every callback that comes for
    # 0.5 s before returning (to look at the context), where spin_once returns to Python
    # after each one (about 30 us a callback here, at three or four callbacks a tick).
    never = Future()
    while context.ok():
        executor.spin_until_future_complete(never, timeout_sec=0.5)


def set_scheduling() -> None:
    """Set this process's scheduling from the environment (UAM_SCHED, UAM_CPUS).

    UAM_SCHED=batch (what `uam run` sets): SCHED_BATCH for this process and the threads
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
    """Pin this process (and the DDS threads it starts) to the cores UAM_CPUS names.

    UAM_CPUS=0,1, say; `uam run` with UAM_PIN=1 does it in composed mode: the nodes on one
    core, the recorder on another.
    """
    cpus = os.environ.get('UAM_CPUS', '').strip()
    if cpus:
        try:
            os.sched_setaffinity(0, {int(c) for c in cpus.split(',')})
        except (ValueError, OSError):
            pass
