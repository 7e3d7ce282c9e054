"""Tests of the graph's two process modes: composed in one uam_container, or isolated.

The two process modes of the graph (issue 8): the nodes composed in one uam_container
(the default) or one process per node (--isolated). Real processes, real DDS, loopback only.

* composed == batch == isolated, bit for bit, on every signal, over 5 s, both controllers;
* a node that raises in its compute ends the run with one line naming it, also when it
  shares its process with the others;
* SIGINT and SIGTERM end a run promptly, in either mode, with no process left behind;
* a real-time composed run at 1 kHz reports its command latencies;
* the container starts like `ros2 run uam_runtime uam_container --ros-args --params-file`.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # before rclpy is loaded

from uam_core import params as params_mod  # noqa: E402
from uam_core.schedule import Simulation  # noqa: E402
from uam_tools import graph  # noqa: E402
from uam_tools.processes import CONTAINER_EXECUTABLE, executable, node_environment  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
DURATION = 5.0


def _batch(controller: str):
    p = params_mod.load(list(params_mod.config_files(CONFIG, 'nominal', controller)))
    sim = Simulation(p)
    for _ in range(int(round(DURATION / sim.tc))):
        sim.tick()
    return sim.trace.arrays()


def _graph(tmp: Path, controller: str, isolated: bool) -> dict:
    """One lockstep run; every node's trace file, keyed by signal."""
    trace = tmp / f'{controller}-{"isolated" if isolated else "composed"}.npz'
    with graph.allocate_domain_id() as lease:
        r = graph.run_graph(CONFIG, 'nominal', controller, duration=DURATION, progress=False,
                            trace_file=trace, domain_id=lease.domain_id, json_out=None,
                            isolated=isolated)
    sim = graph.load_trace(trace)
    part = {tag: graph.load_trace(trace.with_name(f'{trace.stem}_{tag}.npz'))
            for tag in ('clik', 'quad', 'arm')}
    return {'result': r, 'q': sim['q'], 'v': sim['v'], 'wrench_cmd': sim['wrench_cmd'],
            'wrench': sim['wrench'], 'effort': sim['effort'],
            'rotor_speeds': sim['rotor_speeds'], 'kappa_d': part['clik']['kappa_d'],
            'zeta_r': part['clik']['zeta_r'], 'quad_command': part['quad']['command'],
            'arm_command': part['arm']['command'],
            'gains': np.hstack((part['quad']['gains'], part['arm']['gains']))}


@pytest.fixture(scope='module', params=['stwca', 'pid'])
def three_ways(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    return (request.param, _batch(request.param), _graph(tmp, request.param, False),
            _graph(tmp, request.param, True))


SIGNALS = ('q', 'v', 'wrench_cmd', 'wrench', 'effort', 'rotor_speeds', 'kappa_d', 'zeta_r',
           'gains')


def test_composed_equals_batch_equals_isolated_bit_for_bit(three_ways):
    controller, batch, composed, isolated = three_ways
    assert composed['result']['process_mode'] == 'composed'
    assert isolated['result']['process_mode'] == 'isolated'
    n = int(round(DURATION * 1000))
    for name in SIGNALS:
        b = batch[name].reshape(n, -1)
        for mode, run in (('composed', composed), ('isolated', isolated)):
            g = run[name].reshape(n, -1)
            diff = float(np.abs(g - b).max())
            assert diff == 0.0, f'{controller} {mode} {name}: max |graph - batch| = {diff}'
    # the commands the controllers published are the ones the plant held
    for mode, run in (('composed', composed), ('isolated', isolated)):
        assert np.array_equal(run['quad_command'], batch['wrench_cmd'].reshape(n, 4)), mode
        assert np.array_equal(run['arm_command'], isolated['arm_command']), mode
    # the STWCA gains adapted (not a constant the comparison would pass on)
    if controller == 'stwca':
        assert np.ptp(batch['gains'], axis=0).max() > 0.1
    for key in ('pos_rmse', 'rot_rmse', 'pos_max', 'rot_max'):
        assert composed['result'][key] == isolated['result'][key], key


def _ros_run_container(tmp: Path, domain: int, extra: str, nodes=None, timeout=120):
    """Start the container as `ros2 run` does, with the run's settings in a params file.

    Start the container as `ros2 run uam_runtime uam_container --ros-args --params-file`
    does (the colcon-installed console script), with the run's settings in a file.
    """
    settings = tmp / 'settings.yaml'
    settings.write_text(extra)
    argv = [str(executable(CONTAINER_EXECUTABLE))]
    if nodes:
        argv += ['--nodes', ','.join(nodes)]
    argv += ['--ros-args']
    for f in params_mod.config_files(CONFIG, 'nominal', 'pid'):
        argv += ['--params-file', str(f)]
    argv += ['--params-file', str(settings)]
    return subprocess.run(argv, env=node_environment(domain), capture_output=True, text=True,
                          timeout=timeout, start_new_session=True)


def test_container_starts_like_ros2_run_with_a_params_file(tmp_path, domain):
    trace = tmp_path / 'trace.npz'
    out = _ros_run_container(tmp_path, domain, textwrap.dedent(f"""\
        sim_node:
          ros__parameters:
            scenario.duration: 0.5
            trace_file: {trace}
        """))
    assert out.returncode == 0, out.stderr
    counts = {}
    for line in out.stderr.splitlines():
        if ': published {' in line:
            name, _, rest = line.partition(': published ')
            counts[name] = json.loads(rest)
    assert set(counts) == {'sim_node', 'clik_node', 'quad_controller', 'arm_controller'}
    assert counts['sim_node']['/uam/odom'] == 500
    assert counts['clik_node']['/uam/reference/base'] == 500
    assert counts['quad_controller']['/uam/cmd/wrench'] == 500
    assert counts['arm_controller']['/uam/cmd/arm_effort'] == 500
    # published only while someone subscribes (nobody does here; the recorded runs of
    # tests/test_graph_recording.py have them all, published == recorded)
    for node, topic in (('sim_node', '/uam/ee_pose'), ('sim_node', '/uam/rotor_speeds'),
                        ('sim_node', '/uam/disturbance'), ('sim_node', '/uam/diagnostics'),
                        ('clik_node', '/uam/ee_desired'), ('quad_controller', '/uam/diagnostics'),
                        ('arm_controller', '/uam/diagnostics')):
        assert counts[node][topic] == 0, (node, topic)
    tr = graph.load_trace(trace)
    assert tr['meta']['ticks_done'] == 500 and tr['meta']['status'] == 'done'


def test_container_refuses_an_unknown_node_in_one_line(tmp_path, domain):
    out = _ros_run_container(tmp_path, domain, '{}\n', nodes=['sim_node', 'nav_node'])
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and 'unknown node nav_node' in lines[0], out.stderr
    assert 'clik_node' in lines[0]  # the registered ones are listed


_BROKEN_CLIK = textwrap.dedent("""\
    import sys
    from uam_clik_node.clik_node import ClikNode
    from uam_control_node.arm_controller import ArmControllerNode
    from uam_control_node.quad_controller import QuadControllerNode
    from uam_runtime.process import run_nodes
    from uam_sim_node.sim_node import SimNode

    class BrokenClik(ClikNode):
        def _compute(self, k, msgs):
            if k == 100:
                raise ZeroDivisionError('a bug at tick 100')
            super()._compute(k, msgs)

    sys.exit(run_nodes([SimNode, BrokenClik, QuadControllerNode, ArmControllerNode],
                       sys.argv, label='uam_container'))
    """)


def test_a_node_raising_in_its_compute_is_named_in_composed_mode(tmp_path, domain):
    script = tmp_path / 'broken.py'
    script.write_text(_BROKEN_CLIK)
    trace = tmp_path / 'trace.npz'
    (tmp_path / 's.yaml').write_text(f'sim_node:\n  ros__parameters:\n    trace_file: {trace}\n')
    argv = [sys.executable, str(script), '--ros-args']
    for f in params_mod.config_files(CONFIG, 'nominal', 'stwca'):
        argv += ['--params-file', str(f)]
    argv += ['--params-file', str(tmp_path / 's.yaml')]
    out = subprocess.run(argv, env=node_environment(domain), capture_output=True, text=True,
                         timeout=120, start_new_session=True)
    assert out.returncode == 1, out.stderr
    errors = [ln for ln in out.stderr.splitlines() if ': published {' not in ln
              and not ln.startswith('[')]
    assert errors == ['clik_node: t=0.1000 s: ZeroDivisionError: a bug at tick 100'], out.stderr
    assert 'Traceback' not in out.stderr
    tr = graph.load_trace(trace)  # the plant still wrote what ran
    assert tr['meta']['ticks_done'] == 100


def _descendants(pid: int) -> set[int]:
    """Every live descendant of `pid` (by /proc), whatever its process group."""
    children: dict[int, list[int]] = {}
    for d in Path('/proc').iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), ()):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


@pytest.mark.parametrize('mode', ['composed', 'isolated'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_a_signal_ends_the_run_with_no_process_left_and_the_bag_whole(
        tmp_path, domain, mode, sig):
    """SIGINT, SIGTERM, SIGHUP and SIGKILL of uam end a run with no process left behind.

    SIGINT, SIGTERM, SIGHUP (the terminal closed): uam stops every node and the
    recorder, exit 130. SIGKILL of uam itself: its processes die with it (PR_SET_PDEATHSIG),
    the recorder closes its bag, marked as a run that did not finish.
    """
    bag = tmp_path / 'run.mcap'
    logs = tmp_path / 'logs'
    argv = [str(ROOT / '.venv' / 'bin' / 'uam'), 'run', '--duration', '60', '--record',
            str(bag), '--out', str(tmp_path / 'run.csv'), '--log-dir', str(logs)]
    if mode == 'isolated':
        argv.append('--isolated')
    driver_log = logs / ('uam_container.log' if mode == 'composed' else 'sim_node.log')
    uam = subprocess.Popen(argv, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        seen: set[int] = set()
        expected = 2 if mode == 'composed' else 5  # the graph's processes and the recorder
        while time.monotonic() < deadline:
            seen |= _descendants(uam.pid)
            if len(seen) >= expected and driver_log.exists() and \
                    'tick 0 answered' in driver_log.read_text(errors='replace'):
                break
            time.sleep(0.2)
        time.sleep(1.5)  # ticking
        seen |= _descendants(uam.pid)
        assert len(seen) >= expected, seen
        sent = time.monotonic()
        uam.send_signal(sig)
        _, err = uam.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if uam.poll() is None:
            os.killpg(uam.pid, signal.SIGKILL)
            uam.wait()
    if sig == signal.SIGKILL:
        assert uam.returncode == -signal.SIGKILL
        deadline = time.monotonic() + 15  # the orphans' SIGTERM, then their own shutdown
        while any(_alive(p) for p in seen) and time.monotonic() < deadline:
            time.sleep(0.1)
    else:
        assert uam.returncode == 130, err
        assert 'interrupted; all nodes stopped' in err
        assert f'the flight so far is in {bag} (its metrics: uam analyze {bag})' in err, err
    print(f'{mode} {signal.Signals(sig).name}: uam exited {took:.2f} s after the signal')
    # a hang guard, not the target: the 2 s target is measured by benchmarks/bench_composed.py;
    # on a loaded machine the recorder may still drain its backlog (10.2 s seen in CI)
    assert took < 20.0
    left = [p for p in seen if _alive(p)]
    assert not left, f'processes left behind: {left}'
    from uam_tools import bag as bag_mod
    report = bag_mod.check(bag)
    status = report.metadata.get('uam_run_status', {})
    assert status.get('complete') == 'false' and 'did not finish' in status.get('problems', '')
    assert report.readable and report.message_count > 0, report.error


def test_realtime_composed_run_at_1khz_reports_its_latencies(tmp_path, domain):
    import uam_fork  # a child of its server: no import time while the other worker waits
    out = uam_fork.run(['run', '--realtime', '--rtf', '1.0', '--duration', '2', '--json',
                        '--no-record', '--no-progress', '--out', str(tmp_path / 'rt.csv')],
                       env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), timeout=120)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    if out.returncode == 1:  # a loaded machine may not hold 1.0x: said, as a degraded run
        assert r['status'] == 'degraded' and 'real time' in out.stderr, out.stderr
        assert all('real time, not the 1x asked' in p for p in r['problems']), r['problems']
    else:
        assert out.returncode == 0 and r['status'] == 'ok', out.stderr
    assert r['mode'] == 'graph-realtime' and r['process_mode'] == 'composed'
    assert r['control_period_ms'] == pytest.approx(1.0)
    lat = r['command_latency_ms']
    assert lat['samples'] >= 2 * 2000 * 0.99  # both channels, (nearly) every tick
    assert 0.0 < lat['p50'] <= lat['p99'] <= lat['max']
    assert 'missed_ticks' in r and 'failsafe_ticks' in r
    assert r['failsafe_ticks'] == 0
    assert r['pos_rmse'] < 0.2  # it flew the helix (the 10% comparison: the benchmark)


@pytest.mark.parametrize('content, words', [
    ('quad_controler:\n  ros__parameters:\n    x: 1.0\n', 'quad_controler: unknown node'),
    ('/**:\n  ros__parameters:\n    a: 1.0\n    a: 2.0\n', "duplicate key 'a'"),
    (None, 'file not found'),
])
def test_container_checks_each_params_file_whole_before_starting(tmp_path, domain, content,
                                                                 words):
    """What `uam run` refuses before starting, the container refuses too (exit 2, a line)."""
    f = tmp_path / 'extra.yaml'
    if content is not None:
        f.write_text(content)
    argv = [str(executable(CONTAINER_EXECUTABLE)), '--ros-args', '--params-file', str(f)]
    out = subprocess.run(argv, env=node_environment(domain), capture_output=True, text=True,
                         timeout=60, start_new_session=True)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and str(f) in lines[0], out.stderr
