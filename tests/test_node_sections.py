"""Tests that a node-named params section means the same in batch and on the graph.

A node-named section of a params file means the same in batch mode and on the graph
(issue 12, item 5): it may set what that node alone reads (then batch mode, which applies it
to its one set of values, computes the same run), and a key other nodes read too is refused
in both, with one line.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
UAM = str(ROOT / '.venv' / 'bin' / 'uam')

OWN = '''quad_controller:
  ros__parameters:
    control:
      stwca:
        z:
          lambda: 7.5
'''
SHARED = '''quad_controller:
  ros__parameters:
    uav:
      mass: 2.5
'''


def test_every_schema_key_has_a_reader_and_the_table_matches_the_nodes():
    from uam_runtime.parameters import _uses
    for key in params_mod.ALL_SPECS:
        readers = [n for n in params_mod.NODE_NAMES[:4] if params_mod.node_uses(n, key)]
        assert readers, key
        assert all(_uses(n, key) for n in readers)


def test_a_key_of_several_nodes_is_refused_in_a_node_section(tmp_path):
    f = tmp_path / 'shared.yaml'
    f.write_text(SHARED)
    with pytest.raises(params_mod.ParamError) as err:
        params_mod.read_yaml_params(f)
    line = str(err.value)
    assert str(f) in line and 'quad_controller' in line and 'uav.mass' in line
    assert 'sim_node' in line and '/**' in line and '\n' not in line


def test_refused_alike_by_batch_and_by_the_graph(tmp_path, domain):
    f = tmp_path / 'shared.yaml'
    f.write_text(SHARED)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    for argv in ([UAM, 'batch', '--params-file', str(f), '--duration', '0.1'],
                 [UAM, 'run', '--params-file', str(f), '--duration', '0.1', '--no-record']):
        out = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=env)
        assert out.returncode == 2, (argv, out.stderr)
        assert 'uav.mass is read by' in out.stderr and 'Traceback' not in out.stderr


def test_a_key_of_that_node_alone_gives_the_same_run_in_both_modes(tmp_path, domain):
    from uam_tools import graph
    f = tmp_path / 'own.yaml'
    f.write_text(OWN)
    files = list(params_mod.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    p = params_mod.load(files)
    assert p['control.stwca.z.lambda'] == 7.5
    batch = Simulation(p).run(1.0)
    plain = Simulation(params_mod.load(files[:-1])).run(1.0)
    assert batch['pos_rmse'] != plain['pos_rmse']  # the section took effect
    r = graph.run_graph(CONFIG, 'nominal', 'stwca', duration=1.0, progress=False,
                        domain_id=domain, json_out=None, extra_params=[f])
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max', 'variation'):
        assert r[key] == batch[key], key


# Issue 13 item 4: a node file reads like ros2/examples' publisher_member_function.py: its
# __init__ names the topics it publishes and takes, their QoS and the callback of a tick.
NODE_INITS = {
    'uam_sim_node.sim_node:SimNode': (
        ['TOPIC_CLOCK', 'TOPIC_ODOM', 'TOPIC_JOINTS', 'TOPIC_EE_POSE', 'TOPIC_ROTORS',
         'TOPIC_DISTURBANCE', 'TOPIC_DIAGNOSTICS', 'QOS_PUB'],
        ['TOPIC_CMD_WRENCH', 'self._on_wrench', 'TOPIC_CMD_EFFORT', 'self._on_effort',
         'TOPIC_REF_BASE', 'TOPIC_REF_ARM', 'QOS_WATCH']),
    'uam_clik_node.clik_node:ClikNode': (
        ['TOPIC_REF_BASE', 'TOPIC_REF_ARM', 'TOPIC_EE_DESIRED', 'TOPIC_DESIRED_PATH', 'QOS_PUB'],
        ["('odom', TOPIC_ODOM, Odometry)", "('joints', TOPIC_JOINTS, JointState)", 'QOS,',
         'self._compute']),
    'uam_control_node.quad_controller:QuadControllerNode': (
        ['command=(WrenchStamped, TOPIC_CMD_WRENCH)', 'command_qos=QOS_PUB'],
        ["('odom', TOPIC_ODOM, Odometry)", "('base', TOPIC_REF_BASE, MultiDOFJointTrajectory)",
         'input_qos=QOS', 'tick=self._compute']),
    'uam_control_node.arm_controller:ArmControllerNode': (
        ['command=(JointState, TOPIC_CMD_EFFORT)', 'command_qos=QOS_PUB'],
        ["('odom', TOPIC_ODOM, Odometry)", "('joints', TOPIC_JOINTS, JointState)",
         "('arm', TOPIC_REF_ARM, JointTrajectory)", 'input_qos=QOS', 'tick=self._compute']),
}


def _init_source(target: str) -> str:
    """The source of a node class's __init__, read from src/ (no ROS import needed)."""
    import ast

    module, _, cls = target.partition(':')
    package = module.split('.')[0]
    path = ROOT / 'src' / package / (module.replace('.', '/') + '.py')
    text = path.read_text()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef) and node.name == cls:
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and item.name == '__init__':
                    return ast.get_source_segment(text, item)
    raise AssertionError(f'{path}: no {cls}.__init__')


@pytest.mark.parametrize('target', sorted(NODE_INITS))
def test_each_node_init_names_its_topics_qos_and_tick_callback(target):
    source = _init_source(target)
    published, taken = NODE_INITS[target]
    for text in published + taken:
        assert text in source, f'{target}.__init__ does not name {text}'


def test_node_files_stay_under_500_lines():
    """sim_node keeps the plant's node logic; start-up wait and reports are own files.

    sim_node keeps the plant's node logic; its start-up wait and its reports are files of
    their own (issue 13 item 4).
    """
    for package in ('uam_sim_node', 'uam_clik_node', 'uam_control_node', 'uam_runtime'):
        for path in (ROOT / 'src' / package / package).glob('*.py'):
            n = len(path.read_text().splitlines())
            assert n < 500, f'{path.relative_to(ROOT)}: {n} lines'


def test_tick_inputs_other_than_the_graph_table_are_refused_at_start_up(domain):
    """A node's __init__ names its inputs; the plant waits for INPUTS: the two must agree."""
    import rclpy
    from nav_msgs.msg import Odometry

    from uam_runtime.errors import StartupError
    from uam_runtime.interfaces import CLIK, INPUTS, QOS
    from uam_runtime.node import UamNode

    rclpy.init(domain_id=domain)
    try:
        node = UamNode(CLIK, use_sim_time=True)
        with pytest.raises(StartupError, match='clik_node: its tick inputs'):
            node.subscribe_ticks((('odom', '/uam/odom', Odometry),), QOS, 1_000_000, 1e-3,
                                 lambda k, m: None, None, False)
        assert node.raw_inputs == []  # nothing subscribed
        node.subscribe_ticks(INPUTS[CLIK], QOS, 1_000_000, 1e-3, lambda k, m: None, None,
                             False)
        assert [t for t, _, _ in node.raw_inputs] == ['/uam/odom', '/uam/joint_states']
        node.destroy_node()
    finally:
        rclpy.shutdown()
