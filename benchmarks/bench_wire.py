"""What a message costs between two processes: rclpy message objects against serialized bytes.

    .venv/bin/python benchmarks/bench_wire.py [--rounds 3000]

A nav_msgs/Odometry (the plant's state message) goes back and forth between this process
and an echo process, both with rclpy's EventsExecutor, first as message objects
(``publish(msg)``, plain subscriptions), then as bytes (``publish(bytes)``, ``raw=True``),
which is how the nodes exchange their per-tick messages (uam_runtime.cdr). Prints the median
and 95th percentile round trip and the CPU time per round trip on this side, and the cost
of each conversion alone.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'src' / 'uam_tools'), str(ROOT / 'src' / 'uam_core')]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_tools import graph  # noqa: E402

ECHO = """
import sys, rclpy
from nav_msgs.msg import Odometry
from rclpy.experimental.events_executor import EventsExecutor
raw = sys.argv[1] == 'raw'
rclpy.init()
n = rclpy.create_node('uam_bench_echo')
pub = n.create_publisher(Odometry, 'uam_bench_back', 10)
n.create_subscription(Odometry, 'uam_bench_out', pub.publish, 10, raw=raw)
ex = EventsExecutor()
ex.add_node(n)
while rclpy.ok():
    ex.spin_once(timeout_sec=0.5)
"""


def round_trips(domain_id: int, raw: bool, rounds: int) -> dict:
    """Return the round-trip times of an Odometry to an echo process and back [us].

    :param domain_id: the ROS domain of the two processes.
    :param raw: serialized bytes on both sides (else message objects).
    :param rounds: how many round trips.
    """
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.serialization import serialize_message

    env = graph.node_environment(domain_id)
    echo = subprocess.Popen([sys.executable, '-c', ECHO, 'raw' if raw else 'msg'], env=env,
                            start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('uam_bench_wire', context=ctx)
        pub = node.create_publisher(Odometry, 'uam_bench_out', 10)
        msg = Odometry()
        payload = serialize_message(msg) if raw else msg
        state = {'n': 0, 't0': 0.0}
        rtt = []

        def send():
            state['t0'] = time.perf_counter()
            pub.publish(payload)

        def back(_):
            rtt.append(time.perf_counter() - state['t0'])
            state['n'] += 1
            if state['n'] < rounds:
                send()
        node.create_subscription(Odometry, 'uam_bench_back', back, 10, raw=raw)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 or node.count_publishers('uam_bench_back') < 1:
            if time.monotonic() > deadline:
                return {}
            ex.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # let the echo's writer match us too
        send()
        while state['n'] < 100 and time.monotonic() < deadline:  # warm-up
            ex.spin_once(timeout_sec=0.5)
        rtt.clear()
        state['n'] = 0
        cpu0 = time.process_time()
        send()
        while state['n'] < rounds and time.monotonic() < deadline + 60:
            ex.spin_once(timeout_sec=0.5)
        cpu = (time.process_time() - cpu0) / max(1, len(rtt))
        a = np.array(rtt) * 1e6
        return {'median_us': float(np.median(a)), 'p95_us': float(np.percentile(a, 95)),
                'cpu_us': cpu * 1e6}
    finally:
        rclpy.try_shutdown(context=ctx)
        os.killpg(echo.pid, signal.SIGKILL)
        echo.wait()


def conversions() -> dict:
    """Return the cost of one Odometry conversion each way, templates against rclpy [us]."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from uam_core.signals import Odometry as Odom
    from uam_runtime import wire

    w = wire.Wire()
    od = Odom((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), (0.1, 0.2, 0.3), (0.4, 0.5, 0.6))
    data = w.odom(od, 1_000_000)
    msg = deserialize_message(data, Odometry)
    n = 5000
    us = lambda f: timeit.timeit(f, number=n) / n * 1e6  # noqa: E731
    return {'template encode': us(lambda: w.odom(od, 1_000_000)),
            'cdr read': us(lambda: wire.odom_from_bytes(data)),
            'rclpy serialize_message': us(lambda: serialize_message(msg)),
            'rclpy deserialize_message': us(lambda: deserialize_message(data, Odometry))}


def main() -> int:
    """Print the round trips and conversions; return 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rounds', type=int, default=3000)
    args = ap.parse_args()
    print('nav_msgs/Odometry round trip between two processes (EventsExecutor, Fast DDS)')
    for raw in (False, True):
        with graph.allocate_domain_id() as lease:
            r = round_trips(lease.domain_id, raw, args.rounds)
        label = 'serialized bytes' if raw else 'message objects '
        if not r:
            print(f'  {label}  (no match within 30 s)')
            continue
        print(f'  {label}  median {r["median_us"]:6.0f} us   p95 {r["p95_us"]:6.0f} us   '
              f'{r["cpu_us"]:5.0f} us CPU per round trip on this side')
    print('one conversion of an Odometry, in this process:')
    for name, us in conversions().items():
        print(f'  {name:26s} {us:6.1f} us')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
