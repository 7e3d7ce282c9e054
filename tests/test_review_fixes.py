"""What a new user's review found, each fixed (the coordinator's list, items a to f).

a. `uam run` checks every node's parameter files before anything starts, against the
   schema `uam batch` uses: exit 2 with batch's very line, not exit 1 after the nodes.
b. `uam paper` writes into a staging folder and moves the outputs into --out once every
   run is done: an interrupted run leaves the paper in --out whole.
c. `uam bag check` of an MCAP file cut inside its header is a damaged bag: exit 1 (the
   exit-code table of docs/run-guarantees.md), a file that is not a bag exit 2.
d. A conflict across keys names the file that made it (a --params-file read after
   config/uam.yaml), in `uam urdf` as everywhere.
e. `uam sweep plot --metric` refuses a text column, naming the numeric metrics.
f. The trajectory is in `uam batch`'s default CSV name (but the helix's) and in the
   labels of `uam analyze` and `uam compare`.
"""

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

import uam_fork
from conftest import CONFIG, ROOT

from uam_core import params

UAM = str(ROOT / '.venv' / 'bin' / 'uam')
GUARD = 300  # seconds: a hang guard only; no test here measures time


def uam(*args, cwd=ROOT, env=None):
    base = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    base.update(env or {})
    return uam_fork.run(args, cwd=cwd, env=base, timeout=GUARD)  # a child of its server


def one_line(r, code=2):
    """The stderr line of a refusal: exactly one, no traceback, the exit code."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == code, r.stderr[-2000:]
    assert len(lines) == 1 and 'Traceback' not in r.stderr, r.stderr[-2000:]
    return lines[0]


def params_file(tmp_path, name, body):
    f = tmp_path / name
    f.write_text('/**:\n  ros__parameters:\n' + body)
    return f


# -- a. uam run checks the files up front ---------------------------------------------------

BAD_FILES = [
    ('unknown key', '    helix:\n      radiuss: 0.4\n', 'helix.radiuss: unknown parameter'),
    ('bad value', '    uav:\n      mass: -2.0\n', 'uav.mass: value -2.0 must be > 0'),
    ('integer for a double', '    clik:\n      damping: 1\n', 'clik.damping: expected a double'),
    ('wrong trajectory', '    trajectory: spiral\n', "trajectory: 'spiral' is not one of"),
    ('turbulence without wind', '    scenario:\n      dryden:\n'
     '        intensity: [1.0, 1.0, 0.5]\n', 'scenario.wind.speed: must be > 0'),
]


@pytest.mark.parametrize('what,body,words', BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_run_refuses_a_bad_file_at_once_with_the_line_of_batch(tmp_path, what, body, words,
                                                               domain):
    f = params_file(tmp_path, 'bad.yaml', body)
    env = {'ROS_DOMAIN_ID': str(domain)}
    batch = one_line(uam('batch', '--duration', '0.1', '--params-file', f, '--out',
                         tmp_path / 'b.csv', env=env))
    run = uam('run', '--duration', '0.1', '--no-record', '--params-file', f, '--log-dir',
              tmp_path / 'logs', cwd=tmp_path, env=env)
    assert one_line(run) == batch and words in batch, (run.stderr, batch)
    assert not (tmp_path / 'logs').exists() and not (tmp_path / 'runs').exists()  # no node


def test_run_refuses_a_missing_key_at_once(tmp_path, domain):
    config = tmp_path / 'config'
    shutil.copytree(CONFIG, config)
    mission = config / 'mission.yaml'
    mission.write_text(mission.read_text().replace('      yaw: 0.0', ''))
    env = {'ROS_DOMAIN_ID': str(domain)}
    batch = one_line(uam('batch', '--config', config, '--duration', '0.1', '--out',
                         tmp_path / 'b.csv', env=env))
    run = one_line(uam('run', '--config', config, '--duration', '0.1', '--no-record',
                       cwd=tmp_path, env=env))
    assert run == batch and 'missing key initial.yaw' in run


def test_check_run_files_takes_the_nodes_own_settings_and_checks_them(tmp_path):
    from uam_tools.run_commands import check_run_files
    files = params.config_files(CONFIG, 'nominal', 'stwca')
    good = tmp_path / 'good.yaml'
    good.write_text('sim_node:\n  ros__parameters:\n    command_timeout: 5.0\n'
                    '    qos_overrides./uam/odom.publisher.depth: 10\n'
                    '/**:\n  ros__parameters:\n    use_sim_time: false\n')
    p = check_run_files([*files, good])
    assert p == params.load(files)  # the schema's values: the nodes' settings are apart
    for body, words in (('    command_timeout: -1.0\n', 'command_timeout: value -1.0 is out'),
                        ('    lockstep: 1.0\n', 'lockstep: expected true or false'),
                        ('    expected_nodes: [1.0]\n', 'expected a list of strings')):
        bad = tmp_path / 'bad.yaml'
        bad.write_text('sim_node:\n  ros__parameters:\n' + body)
        with pytest.raises(params.ParamError) as err:
            check_run_files([*files, bad])
        assert str(err.value).startswith(f'{bad}: sim_node: ') and words in str(err.value)
    # a key that is no node's setting nor the schema's is unknown, in a node's section too
    bad.write_text('quad_controller:\n  ros__parameters:\n    command_timout: 5.0\n')
    with pytest.raises(params.ParamError, match=f'{bad}: command_timout: unknown parameter'):
        check_run_files([*files, bad])


# -- b. uam paper: staging, then into --out ---------------------------------------------------

def _contents(folder: Path) -> dict:
    return {f.name: f.read_bytes() for f in sorted(folder.iterdir()) if f.is_file()}


def _ctrl_c_kills():
    """Give the child SIGINT's default action, as a terminal's Ctrl-C finds it.

    A pytest-xdist worker ignores SIGINT, and an ignored signal stays ignored in its
    children: Python would then never raise KeyboardInterrupt in `uam`.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _paper_stopped_once_staged(tmp_path, out, *extra):
    """Start a 3 s batch paper into ``out``, SIGINT it once a run is staged.

    :return: (its exit code, its stderr, the staged CSVs seen when the signal went).
    """
    p = subprocess.Popen([UAM, 'paper', '--batch', '--duration', '3', *extra,
                          '--no-progress', '--out', str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True,
                         preexec_fn=_ctrl_c_kills)
    try:
        deadline = time.monotonic() + GUARD
        staged = []
        while time.monotonic() < deadline and not staged:
            staged = [f for d in tmp_path.glob('paper.partial-*') for f in d.glob('*.csv')]
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=GUARD)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return p.returncode, err, staged


def test_paper_writes_into_out_only_once_every_run_is_done(tmp_path):
    out = tmp_path / 'paper'
    r = uam('paper', '--batch', '--duration', '0.05', '--no-progress', '--no-animations',
            '--out', out)
    assert r.returncode == 0, r.stderr
    before = _contents(out)
    assert 'index.html' in before and 'nominal-stwca.csv' in before and 'paper.json' in before
    assert [p.name for p in tmp_path.iterdir()] == ['paper']  # no staging folder left
    assert f'the page: {out / "index.html"}' in r.stdout
    # a second paper into the same folder, interrupted once its first run is written
    code, err, staged = _paper_stopped_once_staged(tmp_path, out, '--force')
    assert staged, 'no run reached the staging folder'
    assert code == 130, err
    assert _contents(out) == before  # the first paper, whole: its page, table and series
    staging = staged[0].parent
    assert f'{out} is as it was; the runs done so far are in {staging}' in err
    assert json.loads((staging / 'paper.json').read_text())['duration'] == 3.0
    assert (staging / 'nominal-stwca.csv').is_file() and not (staging / 'index.html').exists()


def test_a_refused_paper_leaves_no_staging_folder(tmp_path):
    out = tmp_path / 'paper'
    out.mkdir()
    (out / 'rmse_table.txt').write_text('the 30 s table\n')
    r = uam('paper', '--batch', '--duration', '0.05', '--out', out)
    assert 'refusing to replace it' in one_line(r)
    assert [p.name for p in tmp_path.iterdir()] == ['paper']


def test_a_batch_paper_does_not_replace_a_graph_paper(tmp_path):
    """Its bags would stay beside a page that no longer shows them: refused, or --force."""
    out = tmp_path / 'paper'
    out.mkdir()
    (out / 'paper.json').write_text('{"duration": 0.05, "mode": "graph"}\n')
    (out / 'nominal-stwca.mcap').write_bytes(b'a graph bag')
    (out / 'nominal-stwca.gif').write_bytes(b'the graph run animated')
    r = uam('paper', '--batch', '--duration', '0.05', '--out', out)
    assert 'holds a paper of graph runs and their bags' in one_line(r)
    assert sorted(p.name for p in out.iterdir()) == [
        'nominal-stwca.gif', 'nominal-stwca.mcap', 'paper.json']
    r = uam('paper', '--batch', '--duration', '0.05', '--no-progress', '--force',
            '--no-animations', '--out', out)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / 'paper.json').read_text())['mode'] == 'batch'
    # --no-animations draws none and removes the earlier paper's, which showed other runs
    assert not list(out.glob('*.gif')) and ' 0 animations, ' in r.stdout, r.stdout
    page = (out / 'index.html').read_text()
    assert '<h2>Figures</h2>' in page and '<h2>Animations</h2>' not in page


def test_an_interrupted_first_paper_leaves_no_empty_folder(tmp_path):
    """Its folder is made only when the finished runs move in: "as it was" is no folder."""
    out = tmp_path / 'paper'
    code, err, _ = _paper_stopped_once_staged(tmp_path, out)
    assert code == 130, err
    assert not out.exists() and f'{out} is as it was' in err


def test_publish_replaces_the_outputs_and_keeps_other_files(tmp_path):
    from uam_tools.paper import STAMP, publish, staging_dir
    out = tmp_path / 'paper'
    out.mkdir()
    (out / 'nominal-stwca.mcap').write_text('old bag')
    (out / 'notes.txt').write_text('the user\'s')
    staging = staging_dir(out)
    assert staging.parent == tmp_path and staging.name.startswith('paper.partial-')
    (staging / 'nominal-stwca.mcap').write_text('new bag')
    (staging / STAMP).write_text('{}\n')
    publish(staging, out)
    assert _contents(out) == {'nominal-stwca.mcap': b'new bag', 'notes.txt': b"the user's",
                              STAMP: b'{}\n'}
    assert not staging.exists()


# -- c. bag check: a cut header is a damaged bag ---------------------------------------------

@pytest.mark.parametrize('content,code,words', [
    (b'\x89MCAP0\r\n\x01\xff\x00\x00\x00\x00\x00\x00\x00ros2', 1, 'header record is cut'),
    (b'\x89MCAP0\r\n', 1, 'no header record'),
    (b'\x89MCA', 1, 'cut inside the magic'),
    (b'hello, this is a text file\n', 2, 'not an MCAP file'),
    (b'', 2, 'empty file'),
])
def test_bag_check_exit_code_follows_the_table(tmp_path, content, code, words):
    f = tmp_path / 'run.mcap'
    f.write_bytes(content)
    r = uam('bag', 'check', f)
    assert r.returncode == code, r.stderr
    if code == 1:  # reported as a damaged bag, on stdout
        assert r.stdout.startswith(f'{f}: damaged: ')
        assert words in r.stdout and '0 messages recovered' in r.stdout and not r.stderr
        report = json.loads(uam('bag', 'check', f, '--json').stdout)
        assert report['readable'] is False and words in report['error']
        assert report['message_count'] == 0 and report['size_bytes'] == len(content)
    else:
        assert words in one_line(r) and not r.stdout


def test_the_library_still_raises_for_a_bag_with_nothing_to_read(tmp_path):
    from uam_tools import bag
    f = tmp_path / 'cut.mcap'
    f.write_bytes(b'\x89MCAP0\r\n')
    with pytest.raises(bag.DamagedBag) as err:
        bag.check(f)
    assert isinstance(err.value, bag.BagError) and err.value.size == 8
    with pytest.raises(bag.DamagedBag):
        list(bag.read_messages(f, recover=True))


# -- d. the file that made a conflict ---------------------------------------------------------

def test_urdf_names_the_params_file_that_made_a_conflict(tmp_path):
    f = params_file(tmp_path, 'long.yaml', '    arm:\n      link_length: 1.0\n')
    line = one_line(uam('urdf', '--params-file', f))
    assert line.startswith(f'uam urdf: error: {f}: arm.link_inertia_joint: ')
    assert 'config/uam.yaml' not in line


@pytest.mark.parametrize('body,key', [
    ('    uav:\n      rotor_speed_max: 100.0\n', 'uav.rotor_speed_max'),
    ('    uav:\n      rotor_speed_min: 500.0\n', 'uav.rotor_speed_min'),
    ('    arm:\n      link_mass: 1.0\n', 'arm.link_mass'),
    ('    rates:\n      physics: 1500.0\n', 'rates.physics'),
])
def test_a_conflict_names_the_later_file_whichever_key_it_set(tmp_path, body, key):
    f = params_file(tmp_path, 'later.yaml', body)
    files = [*params.config_files(CONFIG, 'nominal', 'stwca'), f]
    with pytest.raises(params.ParamError) as err:
        params.load(files)
    assert str(err.value).startswith(f'{f}: '), (key, str(err.value))


def test_without_the_files_order_the_first_keys_file_is_named():
    raw = {'uav.rotor_speed_min': (2.0, 'a.yaml'), 'uav.rotor_speed_max': (1.0, 'b.yaml')}
    with pytest.raises(params.ParamError, match=r'^a\.yaml: uav\.rotor_speed_min'):
        params.check_consistency({k: v for k, (v, _) in raw.items()}, raw)
    with pytest.raises(params.ParamError, match=r'^b\.yaml: uav\.rotor_speed_min'):
        params.check_consistency({k: v for k, (v, _) in raw.items()}, raw, ['a.yaml', 'b.yaml'])


# -- e. sweep plot refuses a text metric -------------------------------------------------------

def test_sweep_plot_refuses_a_text_column(tmp_path, capsys):
    from uam_tools import cli
    from uam_tools.sweep.plot import PlotError, plot_sweep
    from uam_tools.sweep.results import RESULTS, ResultsWriter, columns, prepare
    from uam_tools.sweep.spec import load_spec
    from uam_tools.sweep.worker import METRICS, NUMERIC_METRICS
    assert 'plant' in METRICS and 'plant' not in NUMERIC_METRICS and 'pos_rmse' in NUMERIC_METRICS
    spec = tmp_path / 's.yaml'
    spec.write_text('grid:\n  helix.radius: [0.3, 0.6]\n')
    sweep = load_spec(spec, CONFIG)
    out = tmp_path / 'o'
    header = columns(['helix.radius'])
    prepare(out, sweep, header, resume=False)
    w = ResultsWriter(out / RESULTS, header)
    for r in sweep.runs:
        w.write({'sweep_id': sweep.sweep_id, 'run_id': r.run_id, 'scenario': r.scenario,
                 'controller': r.controller, **r.values, 'pos_rmse': 0.01, 'plant': 'multibody',
                 'status': 'ok'})
    w.close()
    with pytest.raises(PlotError) as err:
        plot_sweep(out, 'plant')
    assert 'not a number' in str(err.value) and ', '.join(NUMERIC_METRICS) in str(err.value)
    assert not (out / 'figures').exists()  # no empty figure
    assert cli.main(['sweep', 'plot', str(out), '--metric', 'plant']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '--metric plant: not a number' in err
    assert [f.name for f in plot_sweep(out, 'pos_rmse')] == ['pos_rmse-vs-helix.radius.png']
    spec.write_text('metric: plant\ngrid:\n  helix.radius: [0.3, 0.6]\n')
    with pytest.raises(Exception, match="metric: 'plant' is not one of pos_rmse"):
        load_spec(spec, CONFIG)


# -- f. the trajectory in names and labels -------------------------------------------------------

def test_batch_default_csv_names_a_trajectory_other_than_the_helix(tmp_path):
    from uam_tools.cli import default_batch_csv
    assert default_batch_csv('nominal', 'stwca', 'helix') == Path('runs/batch-nominal-stwca.csv')
    assert default_batch_csv('tip_mass', 'pid', 'lemniscate') == Path(
        'runs/batch-tip_mass-pid-lemniscate.csv')
    for extra in ((), ('--trajectory', 'lemniscate'), ('--trajectory', 'pick_and_place')):
        r = uam('batch', '--duration', '0.05', *extra, '--record',
                f'{extra[-1] if extra else "helix"}.mcap', cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / 'runs').iterdir()) == [
        'batch-nominal-stwca-lemniscate.csv', 'batch-nominal-stwca-pick_and_place.csv',
        'batch-nominal-stwca.csv']
    r = uam('analyze', 'lemniscate.mcap', '--json', cwd=tmp_path)
    assert json.loads(r.stdout)['trajectory'] == 'lemniscate'
    r = uam('analyze', 'lemniscate.mcap', cwd=tmp_path)
    assert r.stdout.startswith('scenario nominal, controller stwca, trajectory lemniscate, ')
    r = uam('compare', 'helix.mcap', 'lemniscate.mcap', 'pick_and_place.mcap', cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    head = r.stdout.splitlines()[0].split()
    assert head == ['nominal/stwca', 'nominal/stwca/lemniscate',
                    'nominal/stwca/pick_and_place']


def test_a_label_leaves_out_the_helix_and_a_trajectory_the_bag_did_not_record():
    from uam_tools.analysis import run_label
    assert run_label({'scenario': 'nominal', 'controller': 'pid'}) == 'nominal/pid'
    assert run_label({'scenario': 'nominal', 'controller': 'pid',
                      'trajectory': 'helix'}) == 'nominal/pid'
    assert run_label({'scenario': 'tip_mass', 'controller': 'pid',
                      'trajectory': 'lemniscate'}) == 'tip_mass/pid/lemniscate'
