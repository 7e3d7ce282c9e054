"""Tests of foreign publishers on the run's domain (issue 12, item 1).

Foreign publishers on the run's domain (issue 12, item 1): a node that answers each
/clock with its own wrench (U1 = 0 and large torques, or NaN) does not fly a composed run,
is named by node and topic, and stays out of the bag; isolated, where a message cannot be
told from the graph's, the run says it is degraded.
"""

from __future__ import annotations

import math
import os
import threading

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools import bag, graph  # noqa: E402

from test_graph import CONFIG, _rclpy_context  # noqa: E402

DURATION = 30.0  # s: the intruder is discovered during the run (in 0.5-2 s, more on a loaded
# machine), not before it; a composed run flies 10 s in 2-3 s of wall time, and fresh-clone
# CIs of 2026-12-25 saw runs of 6 s and of 10 s end before the intruder answered a clock
# An isolated run flies several times slower than a composed one (a DDS hop per message):
# 4 s of it last longer in wall time than the composed 10 s, and discovery is all its test
# needs of the length (its assertions are of the intruder being named, not of the flight).
ISOLATED_DURATION = 4.0
INTRUDER = 'uam_intruder'


def _fly_with_intruder(tmp_path, domain, value, isolated=False, duration=DURATION):
    """Run for `duration` s while INTRUDER answers every /clock with a wrench of `value`.

    A run of `duration` s (default DURATION) while INTRUDER answers every /clock with a
    wrench of `value` (U1, U2, U3, U4) stamped with that clock's time.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    ctx = _rclpy_context(domain)
    node = rclpy.create_node(INTRUDER, context=ctx)
    pub = node.create_publisher(WrenchStamped, '/uam/cmd/wrench', 10)
    sent = [0]

    def answer(clock):
        m = WrenchStamped()
        m.header.stamp = clock.clock
        m.header.frame_id = 'base_link'
        m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = value
        pub.publish(m)
        sent[0] += 1

    node.create_subscription(Clock, '/clock', answer, 100)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    box = {}

    def run():
        try:
            box['r'] = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=duration,
                                       progress=False, domain_id=domain, json_out=None,
                                       timeout=120, record=tmp_path / 'run.mcap',
                                       log_dir=tmp_path / 'logs', isolated=isolated)
        except Exception as exc:  # noqa: BLE001 - re-raised below
            box['e'] = exc
    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            ex.spin_once(timeout_sec=0.01)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if 'e' in box:
        raise box['e']
    assert sent[0] > 20, f'the intruder answered {sent[0]} clocks'
    return box['r']


@pytest.fixture(scope='module')
def clean():
    p = params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', 'stwca')))
    return Simulation(p).run(DURATION)


@pytest.mark.parametrize('value', [(0.0, 5.0, -5.0, 2.0), (math.nan,) * 4],
                         ids=['hijack', 'nan'])
def test_a_foreign_wrench_neither_flies_a_composed_run_nor_enters_its_bag(tmp_path, domain,
                                                                          clean, value):
    r = _fly_with_intruder(tmp_path, domain, value)
    # the metrics of the clean run, bit for bit (composed == batch)
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max'):
        assert r[key] == clean[key], key
    assert r['variation'] == clean['variation']
    assert r['rejected_commands'] == {'wrench': 0, 'effort': 0}  # NaN never reached the plant
    # named, kept out, and the run is not degraded by it
    assert INTRUDER in r['foreign_publishers']['/uam/cmd/wrench']
    assert r['foreign_kept_out'] is True and r['status'] == 'ok', r['problems']
    # the bag holds the graph's own messages only: one wrench a tick
    assert r['published'] == r['recorded']
    assert r['recorded']['/uam/cmd/wrench'] == int(DURATION * 1000)
    wrenches = [m for m in bag.read_messages(tmp_path / 'run.mcap', '/uam/cmd/wrench')]
    assert len(wrenches) == int(DURATION * 1000)


def test_isolated_a_foreign_wrench_makes_the_run_degraded_and_named(tmp_path, domain):
    r = _fly_with_intruder(tmp_path, domain, (0.0, 5.0, -5.0, 2.0), isolated=True,
                           duration=ISOLATED_DURATION)
    assert INTRUDER in r['foreign_publishers']['/uam/cmd/wrench']
    assert r['foreign_kept_out'] is False and r['status'] == 'degraded'
    assert any('foreign publishers' in p and INTRUDER in p for p in r['problems'])
    status = bag.check(tmp_path / 'run.mcap').metadata['uam_run_status']
    assert status['complete'] == 'false' and INTRUDER in status['problems']


def test_a_clean_run_names_no_foreign_publisher(tmp_path, domain):
    r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=0.3, progress=False,
                        domain_id=domain, json_out=None, timeout=120)
    assert 'foreign_publishers' not in r and r['status'] == 'ok'
