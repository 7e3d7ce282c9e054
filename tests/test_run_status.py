"""Tests of a run that tells the truth about itself (issue 12, item 2).

A run that tells the truth about itself (issue 12, item 2): lost messages, a flight on
the failsafe and real time not held make a finished run 'degraded'; the recorder writes
what it knows into the bag (uam_run_status); `uam run` ends such a run with exit 1.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from uam_tools import results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _realtime(**kw):
    r = {'mode': 'graph-realtime', 'ticks': 3000, 'steps': 15000, 'failsafe_ticks': 0,
         'real_time_factor': 1.0, 'target_real_time_factor': 1.0}
    r.update(kw)
    return r


def test_a_clean_run_has_no_problems():
    assert results.run_problems(_realtime()) == []
    assert results.run_problems({'mode': 'graph-lockstep', 'steps': 10,
                                 'real_time_factor': 0.01}) == []  # lockstep: no pace asked
    assert results.degraded_line({'problems': []}) == ''


def test_failsafe_and_pace_are_problems_past_their_bounds():
    assert results.run_problems(_realtime(failsafe_ticks=30)) == []  # 1%: a late command
    (line,) = results.run_problems(_realtime(failsafe_ticks=31))
    assert '31 of 3000 ticks' in line and 'failsafe' in line
    assert results.run_problems(_realtime(real_time_factor=0.9)) == []
    (line,) = results.run_problems(_realtime(real_time_factor=0.5,
                                             target_real_time_factor=50.0))
    assert '0.5x' in line and '50x' in line
    both = results.run_problems(_realtime(failsafe_ticks=3000, real_time_factor=0.1))
    assert len(both) == 2
    line = results.degraded_line({'problems': both, 'bag': 'x.mcap', 'log_dir': '/tmp/l'})
    assert line.startswith('degraded: ') and 'uam_run_status' in line and '/tmp/l' in line
    assert '\n' not in line


def test_the_bag_status_counts_what_the_recorder_holds(tmp_path: Path):
    status = tmp_path / 'run_status.json'
    status.write_text(json.dumps({'published': {'/a': 10, '/b': 5}, 'problems': []}))
    ok = results.bag_status(status, {'/a': 10, '/b': 5}, {})
    assert ok == {'complete': 'true', 'problems': '[]'}
    lost = results.bag_status(status, {'/a': 3, '/b': 5}, {})
    assert lost['complete'] == 'false'
    (line,) = json.loads(lost['problems'])
    assert line == 'recorded 3 of 10 messages on /a (3 of 10)'
    status.write_text(json.dumps({'published': {'/a': 1}, 'problems': ['ran slow']}))
    told = json.loads(results.bag_status(status, {'/a': 1}, {'/a': 2})['problems'])
    assert told[0] == 'ran slow' and 'readable stamp' in told[1]


def test_a_bag_whose_run_never_said_it_ended_is_incomplete(tmp_path: Path):
    gone = results.bag_status(tmp_path / 'missing.json', {'/a': 4}, {})
    assert gone['complete'] == 'false' and 'did not finish' in gone['problems']
    bad = tmp_path / 'bad.json'
    bad.write_text('{"published": 3')
    assert 'unreadable run status' in results.bag_status(bad, {}, {})['problems']


def test_a_run_that_cannot_hold_its_pace_exits_1_and_its_bag_says_so(tmp_path, domain):
    """--rtf 50 at 1 kHz asks for 20 us a tick: no machine here flies it.

    The run finishes, prints its metrics, ends with one line and exit 1, and the bag is marked.
    """
    import uam_fork
    from uam_tools import bag

    record = tmp_path / 'fast.mcap'
    # (children of tests/uam_fork.py's server: this test runs alone, the import time of
    # three fresh interpreters would hold the other worker too)
    out = uam_fork.run(['run', '--realtime', '--rtf', '50', '--duration', '0.5', '--json',
                        '--no-progress', '--record', str(record), '--out',
                        str(tmp_path / 'fast.csv')],
                       env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), timeout=120)
    assert out.returncode == 1, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith('uam run: degraded: ran at ') and 'not the 50x asked' in last
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r['status'] == 'degraded' and r['published'] == r['recorded']
    report = bag.check(record)
    status = report.metadata['uam_run_status']
    assert status['complete'] == 'false'
    assert json.loads(status['problems']) == r['problems']
    ran = json.loads(report.metadata['uam_run']['parameters'])
    assert ran['scenario.duration'] == 0.5  # what ran, not the scenario file's 30 s
    # bag check and analyze repeat it
    checked = uam_fork.run(['bag', 'check', str(record)], timeout=60)
    assert checked.returncode == 0 and 'intact' in checked.stdout  # the file is whole
    assert 'run: INCOMPLETE: ran at ' in checked.stdout
    analyzed = uam_fork.run(['analyze', str(record)], timeout=120)
    assert analyzed.returncode == 0, analyzed.stderr
    assert 'the run it recorded was not complete' in analyzed.stderr


def test_plots_break_lines_at_lost_data_and_number_repeated_cases():
    import numpy as np

    from uam_tools import plots
    t = np.array([0.0, 0.001, 0.002, 0.010, 0.011])  # ticks 3-9 lost
    y = np.arange(5.0)
    tg, yg = plots._gapped(t, y)
    assert np.isnan(tg[3]) and np.isnan(yg[3]) and len(tg) == 6
    assert np.array_equal(tg[[0, 1, 2, 4, 5]], t)
    whole = plots._gapped(t[:3], y[:3])
    assert np.array_equal(whole[0], t[:3])  # nothing missing: unchanged

    class Run:
        def __init__(self, controller):
            self.controller = controller
    assert plots._labels([Run('stwca'), Run('pid')]) == ['STWCA', 'PID']
    assert plots._labels([Run('stwca'), Run('stwca'), Run('pid')]) == [
        'STWCA (1)', 'STWCA (2)', 'PID']


def test_fig10_keeps_a_bar_for_each_of_two_runs_of_one_case():
    from uam_tools import plots
    metrics = [{'scenario': 'nominal', 'controller': 'stwca'},
               {'scenario': 'nominal', 'controller': 'stwca'},
               {'scenario': 'nominal', 'controller': 'pid'}]
    assert plots._run_keys(metrics) == ['stwca (1)', 'stwca (2)', 'pid']
    assert plots._colour('stwca (2)') == plots._colour('stwca')


def test_a_recorder_stalled_past_the_end_makes_the_run_degraded(tmp_path, domain):
    """A recorder stopped from the first ticks to the end: what it never got is reported.

    The recorder stopped (SIGSTOP) from the first ticks to after the graph has gone
    (UAM_ACK_BUDGET=1: the nodes wait 1 s for its acknowledgements, not 30): what it never
    took is lost, and the run says so: degraded, the bag marked incomplete, the loss named.
    """
    import signal
    import threading
    import time

    from uam_tools import bag, graph

    def stall(procs, domain_id):
        rec, driver = procs['recorder'], procs['sim_node']

        def later():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and 'tick 0 answered' not in (
                    driver.log.read_text(errors='replace') if driver.log.exists() else ''):
                time.sleep(0.01)
            rec.signal(signal.SIGSTOP)  # uam's stop sends SIGCONT with its SIGINT
        threading.Thread(target=later, daemon=True).start()

    path = tmp_path / 'stalled.mcap'
    old = os.environ.get('UAM_ACK_BUDGET')
    os.environ['UAM_ACK_BUDGET'] = '1'
    try:
        r = graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=1.0,
                            progress=False, domain_id=domain, json_out=None, record=path,
                            isolated=True, on_started=stall, timeout=120)
    finally:
        if old is None:
            os.environ.pop('UAM_ACK_BUDGET')
        else:
            os.environ['UAM_ACK_BUDGET'] = old
    lost = {t: (r['recorded'].get(t, 0), n) for t, n in r['published'].items()
            if r['recorded'].get(t, 0) != n}
    assert lost, 'nothing was lost: the stall did not outlast the graph'
    assert r['status'] == 'degraded'
    assert any(p.startswith('recorded ') and ' of ' in p for p in r['problems']), r['problems']
    report = bag.check(path)
    status = report.metadata['uam_run_status']
    assert status['complete'] == 'false' and 'recorded ' in status['problems']


def test_a_stopped_graph_process_ends_the_run_naming_it(tmp_path, domain):
    """SIGSTOP of the container: after UAM_STOPPED_LIMIT s `uam` ends the run naming it.

    SIGSTOP of the container holds the whole lockstep graph and nothing inside it can
    say so: after UAM_STOPPED_LIMIT seconds `uam` ends the run, naming the process.
    """
    import signal
    import threading
    import time

    import pytest

    from uam_tools import graph

    def stop(procs, domain_id):
        driver = procs['uam_container']

        def later():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and 'tick 0 answered' not in (
                    driver.log.read_text(errors='replace') if driver.log.exists() else ''):
                time.sleep(0.01)
            driver.signal(signal.SIGSTOP)
        threading.Thread(target=later, daemon=True).start()

    old = os.environ.get('UAM_STOPPED_LIMIT')
    os.environ['UAM_STOPPED_LIMIT'] = '2'
    started = time.monotonic()
    try:
        with pytest.raises(graph.GraphError) as err:
            graph.run_graph(ROOT / 'config', 'nominal', 'stwca', duration=60.0,
                            progress=False, domain_id=domain, json_out=None,
                            record=tmp_path / 'stopped.mcap', on_started=stop, timeout=120)
    finally:
        if old is None:
            os.environ.pop('UAM_STOPPED_LIMIT')
        else:
            os.environ['UAM_STOPPED_LIMIT'] = old
    assert str(err.value).startswith('uam_container is stopped (SIGSTOP) for more than 2 s')
    assert time.monotonic() - started < 60


def test_a_file_that_would_block_is_not_a_parameter_file(tmp_path, monkeypatch):
    """A non-blocking read of /proc/kmsg that returns None: one line, no traceback.

    /proc/kmsg is a 'regular' file whose non-blocking read returns nothing (None):
    one line, no traceback.
    """
    from uam_core import params

    f = tmp_path / 'looks_regular.yaml'
    f.write_text('/**: {}\n')

    class WouldBlock:
        def __init__(self, fd, mode):
            self._f = open(fd, mode)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._f.close()

        def fileno(self):
            return self._f.fileno()

        def read(self, n):
            return None  # what a non-blocking read of /proc/kmsg gives
    from uam_core import param_files
    monkeypatch.setattr(param_files.os, 'fdopen', WouldBlock)
    import pytest
    with pytest.raises(params.ParamError, match='not readable without waiting'):
        params.read_text_file(f)
