"""Tests that hostile and impossible input is refused with one line, before anything starts.

Hostile and impossible input is refused with one line, before anything starts (issue 12
items 6 and 7): parameter files past a bound (size, nesting, aliases), inputs that are not
regular files, a bad ROS_DOMAIN_ID, numbers outside what the nodes accept, an unwritable
bag, a model the rotors cannot lift, a short paper over the full one, a closed pipe.

Each command runs as a user runs it, under a timeout that only guards against a hang (a
FIFO or an alias bomb used to block or run for minutes): no test here measures time.
"""

import json
import os
import subprocess
import sys

import pytest

import uam_fork
from conftest import CONFIG, ROOT

from uam_core import params

HANG_GUARD = 120  # seconds; the refusals take well under one


def uam(*args, cwd=ROOT, env=None, stdout=subprocess.PIPE):
    base = {**os.environ, 'PYTHONPATH': f'{ROOT}/src/uam_core:{ROOT}/src/uam_runtime:'
                                        f'{ROOT}/src/uam_tools'}
    base.update(env or {})
    if stdout is subprocess.PIPE:  # captured: a child of tests/uam_fork.py's loaded server
        return uam_fork.run(args, cwd=cwd, env=base, timeout=HANG_GUARD)
    return subprocess.run([sys.executable, '-m', 'uam_tools.entry', *args], cwd=cwd,
                          env=base, stdout=stdout, stderr=subprocess.PIPE, text=True,
                          timeout=HANG_GUARD)


def refused(r, *words, code=2, usage=False):
    """Check one line on stderr with every word, no traceback, and the exit code.

    One line on stderr with every word, no traceback, the exit code; usage: argparse's
    usage lines come first, the error is the last line.
    """
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == code, r.stderr[-2000:]
    assert 'Traceback' not in r.stderr, r.stderr[-2000:]
    if usage:
        assert lines[0].startswith('usage: ') and all(ln.startswith(' ') for ln in lines[1:-1])
        lines = lines[-1:]
    assert len(lines) == 1, r.stderr[-2000:]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def section(body: str) -> str:
    return '/**:\n  ros__parameters:\n' + body


def deep(levels):
    return section('    a: ' + '[' * levels + ']' * levels + '\n')


def alias_bomb(levels=25, fan=9):
    lines = ['    l0: &l0 {x: 1.0, y: 2.0}']
    for i in range(1, levels):
        refs = ', '.join(f'k{j}: *l{i - 1}' for j in range(fan))
        lines.append(f'    l{i}: &l{i} {{{refs}}}')
    return section('\n'.join(lines) + '\n')


def sequence_bomb(levels=25, fan=9):
    lines = ['    l0: &l0 [1.0, 2.0]']
    for i in range(1, levels):
        lines.append(f'    l{i}: &l{i} [' + ', '.join([f'*l{i - 1}'] * fan) + ']')
    return section('\n'.join(lines) + '\n')


@pytest.mark.parametrize('text,words', [
    (deep(500), 'nested more than'),
    (alias_bomb(), 'aliases expanded'),
    (sequence_bomb(), 'aliases expanded'),
    (section('    a: &a {b: *a}\n'), 'contains itself'),
    (section('    a: [' + '0.0, ' * 30000 + ']\n'), 'more than'),
], ids=['nested 500', 'mapping alias bomb', 'sequence alias bomb', 'recursive', 'wide'])
def test_yaml_past_a_bound_is_refused(tmp_path, text, words):
    f = tmp_path / 'hostile.yaml'
    f.write_text(text)
    with pytest.raises(params.ParamError) as err:
        params.read_yaml_params(f)
    assert str(err.value).startswith(f'{f}: ') and words in str(err.value)
    assert '\n' not in str(err.value)
    refused(uam('batch', '--duration', '0.01', '--params-file', str(f)), str(f), words)


def test_a_file_past_1_mib_is_refused_unread(tmp_path):
    f = tmp_path / 'big.yaml'
    with open(f, 'w') as out:
        out.write(section('    a: [\n'))
        out.write('      0.0,\n' * 300_000)  # 3.3 MB: the 50 MB list took 211 s to fail
        out.write('    ]\n')
    refused(uam('batch', '--params-file', str(f)), str(f), 'bytes', str(params.MAX_FILE_BYTES))


def test_the_repository_files_are_far_inside_the_bounds():
    for f in [CONFIG / 'uam.yaml', CONFIG / 'mission.yaml',
              *(CONFIG / 'controllers').glob('*.yaml'), *(CONFIG / 'scenarios').glob('*.yaml')]:
        assert f.stat().st_size < params.MAX_FILE_BYTES // 100, f
        params.read_yaml_params(f)


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / 'pipe.mcap'
    os.mkfifo(path)
    return path


@pytest.mark.parametrize('kind', ['fifo', 'device', 'folder'])
def test_params_file_that_is_not_a_regular_file(tmp_path, fifo, kind):
    path = {'fifo': fifo, 'device': '/dev/zero', 'folder': tmp_path}[kind]
    refused(uam('batch', '--duration', '0.01', '--params-file', str(path)), str(path),
            'not a regular file')


@pytest.mark.parametrize('command', [('analyze',), ('bag', 'check'), ('plot',), ('replay',),
                                     ('compare',)])
def test_bag_commands_refuse_a_fifo(fifo, command, domain):
    files = (str(fifo), '/dev/zero') if command == ('compare',) else (str(fifo),)
    r = uam(*command, *files, env={'ROS_DOMAIN_ID': str(domain)})
    refused(r, str(fifo), 'not a regular file (a FIFO)')


def test_a_fifo_as_output_is_refused(fifo):
    refused(uam('batch', '--duration', '0.01', '--out', str(fifo)), '--out', str(fifo))


@pytest.mark.parametrize('value', ['abc', '233', '-1', '1e3'])
@pytest.mark.parametrize('command', [('run', '--duration', '0.1', '--no-record'),
                                     ('replay', 'none.mcap'),
                                     ('paper', '--duration', '0.1')])
def test_bad_ros_domain_id_is_refused_before_anything_starts(tmp_path, value, command):
    r = uam(*command, cwd=tmp_path, env={'ROS_DOMAIN_ID': value})
    refused(r, 'ROS_DOMAIN_ID', repr(value), '0..232')
    assert not (tmp_path / 'runs').exists() and not (tmp_path / 'out').exists()


@pytest.mark.parametrize('args,option', [
    (('batch', '--duration', '1e308'), '--duration'),
    (('paper', '--batch', '--duration', '1e7'), '--duration'),
    (('run', '--duration', '1e308'), '--duration'),
    (('run', '--realtime', '--rtf', '1e5'), '--rtf'),
    (('run', '--realtime', '--rtf', '1e-6'), '--rtf'),
    (('run', '--command-timeout', '1e9'), '--command-timeout'),
    (('run', '--command-timeout', '0.001'), '--command-timeout'),
    (('replay', 'none.mcap', '--rate', '1e-300'), '--rate'),
    (('replay', 'none.mcap', '--rate', '1e300'), '--rate'),
])
def test_numbers_outside_what_the_nodes_accept_are_usage_errors(tmp_path, args, option):
    line = refused(uam(*args, cwd=tmp_path), f'argument {option}', 'must be in', usage=True)
    assert not (tmp_path / 'runs').exists(), line


def test_the_command_line_bounds_are_the_nodes_bounds():
    from uam_runtime.parameters import NODE_PARAMS
    from uam_tools import run_commands
    sim = NODE_PARAMS['sim_node']
    for parse, spec in ((run_commands.RTF, sim['real_time_factor']), (run_commands.COMMAND_TIMEOUT,
                                                                      sim['command_timeout'])):
        assert parse(str(spec.low)) == spec.low and parse(str(spec.high)) == spec.high
    assert run_commands.DURATION(str(params.SCENARIO_SPECS['scenario.duration'].high)) == 1e6


def test_unwritable_record_is_found_before_the_nodes_start(tmp_path, domain):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder\n')
    r = uam('run', '--duration', '0.1', '--record', str(blocker / 'run.mcap'), cwd=tmp_path,
            env={'ROS_DOMAIN_ID': str(domain)})
    refused(r, '--record', str(blocker / 'run.mcap'), 'cannot create')
    assert 'uam-run-' not in r.stderr  # no node ran, so no log folder is named


@pytest.fixture
def heavy(tmp_path):
    f = tmp_path / 'heavy.yaml'
    f.write_text(section('    uav:\n      mass: 999.0\n'))
    return f


def test_a_model_the_rotors_cannot_lift_is_refused_in_batch(heavy):
    line = refused(uam('batch', '--duration', '0.1', '--params-file', str(heavy)), str(heavy),
                   'cannot lift', '120 N', 'uav.mass')
    assert '9802.15 N' in line  # (999 + 2 x 0.1) kg x 9.81 m/s^2


def test_lift_counts_the_payload():
    p = params.load(params.config_files(CONFIG, 'tip_mass', 'stwca'))
    params.check_consistency(p)  # the repository's model lifts its payload
    with pytest.raises(params.ParamError, match='cannot lift.*tip weight 120 N'):
        params.check_consistency({**p, 'scenario.tip_weight': 120.0})
    with pytest.raises(params.ParamError, match='cannot lift'):
        params.check_consistency({**p, 'uav.rotor_speed_max': 400.0})  # hover needs 424


def test_other_unphysical_models():
    p = params.load(params.config_files(CONFIG, 'nominal', 'stwca'))
    with pytest.raises(params.ParamError, match='uav.inertia: Izz = 3 exceeds the sum'):
        params.check_consistency({**p, 'uav.inertia': (1.0, 1.0, 3.0)})
    params.check_consistency({**p, 'uav.inertia': (1.0, 1.0, 2.0)})  # a flat plate
    with pytest.raises(params.ParamError, match='rotor_speed_min.*neither hover nor descend'):
        params.check_consistency({**p, 'uav.rotor_speed_min': 500.0})  # hover needs 424
    params.check_consistency({**p, 'uav.rotor_speed_min': 300.0})


@pytest.mark.parametrize('command', [('run', '--no-record', '--log-dir', 'logs'), ('paper',),
                                     ('paper', '--batch')])
def test_a_model_the_rotors_cannot_lift_is_refused_before_the_graph_starts(heavy, tmp_path,
                                                                           domain, command):
    r = uam(*command, '--duration', '0.1', '--no-progress', '--params-file', str(heavy),
            cwd=tmp_path, env={'ROS_DOMAIN_ID': str(domain)})
    refused(r, str(heavy), 'cannot lift', '120 N')
    assert list(tmp_path.iterdir()) == [heavy]  # no node started, nothing written


def test_the_sim_node_refuses_a_model_the_rotors_cannot_lift(heavy, tmp_path, domain):
    from uam_tools import graph
    with pytest.raises(graph.GraphError) as err:
        graph.run_graph(CONFIG, 'nominal', 'stwca', duration=0.1, extra_params=[heavy],
                        progress=False, domain_id=domain, log_dir=tmp_path / 'logs',
                        timeout=120, json_out=None)
    assert err.value.node == 'sim_node' and 'cannot lift' in str(err.value)


def test_a_short_paper_never_replaces_the_full_one(tmp_path):
    full = tmp_path / 'out' / 'paper'
    full.mkdir(parents=True)
    (full / 'nominal-stwca.mcap').write_bytes(b'a 30 s bag')
    (full / 'rmse_table.txt').write_text('the 30 s table\n')
    r = uam('paper', '--batch', '--duration', '0.05', '--no-progress', '--no-animations',
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (full / 'nominal-stwca.mcap').read_bytes() == b'a 30 s bag'
    assert (full / 'rmse_table.txt').read_text() == 'the 30 s table\n'
    short = tmp_path / 'out' / 'paper-0.05s'
    assert json.loads((short / 'paper.json').read_text())['duration'] == 0.05
    assert (short / 'rmse_table.txt').exists()
    # into the full paper's folder only with --force; the same duration again is fine
    refused(uam('paper', '--batch', '--duration', '0.05', '--out', 'out/paper', cwd=tmp_path),
            'out/paper', 'full-length', '--force')
    assert (full / 'rmse_table.txt').read_text() == 'the 30 s table\n'
    refused(uam('paper', '--batch', '--out', 'out/paper-0.05s', cwd=tmp_path), '0.05 s runs')
    r = uam('paper', '--batch', '--duration', '0.05', '--no-animations', '--out',
            'out/paper-0.05s', cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_graph_series_never_replaces_an_earlier_run(tmp_path, monkeypatch):
    from uam_tools.run_commands import default_bag, default_series
    monkeypatch.chdir(tmp_path)
    bag = default_bag('nominal', 'stwca')
    assert default_series('nominal', 'stwca', bag) == bag.with_suffix('.csv')
    first = default_series('nominal', 'stwca', None)
    first.parent.mkdir(parents=True, exist_ok=True)
    first.write_text('t\n')
    second = default_series('nominal', 'stwca', None)
    assert second != first and not second.exists() and second.name.startswith('graph-')
    bag.write_bytes(b'')
    assert default_bag('nominal', 'stwca') != bag


def test_closed_pipe_is_not_a_traceback(tmp_path):
    path = tmp_path / 'run.mcap'
    r = uam('batch', '--duration', '0.05', '--record', str(path), '--out', str(tmp_path / 'a.csv'))
    assert r.returncode == 0, r.stderr
    read_end, write_end = os.pipe()
    os.close(read_end)  # as `| head` that has left
    try:
        r = uam('bag', 'check', str(path), stdout=write_end)
    finally:
        os.close(write_end)
    assert 'Traceback' not in r.stderr and 'BrokenPipe' not in r.stderr, r.stderr
    assert r.returncode == 141
