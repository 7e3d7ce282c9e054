"""Tests of `uam paper` on the node graph with runs side by side (uam_tools.paper_runs).

`uam paper` on the node graph with runs side by side (uam_tools.paper_runs): the same
numbers as batch mode, a domain id per run, and a signal that stops every run and leaves
the folder's paper as it was (the runs write into a staging folder beside it).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

from test_composed import _alive, _descendants

ROOT = Path(__file__).resolve().parents[1]
UAM = str(ROOT / '.venv' / 'bin' / 'uam')


def _env_without_domain() -> dict:
    """Each run takes a free, locked domain id of its own; discovery stays on loopback.

    Each run takes a free, locked domain id of its own (as scripts/run-paper.sh does);
    discovery stays on loopback.
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_DOMAIN_ID', None)
    return env


def test_two_runs_at_a_time_give_batch_modes_numbers(tmp_path):
    from uam_core import params
    from uam_core.schedule import Simulation
    from uam_tools.paper import CONTROLLERS, SCENARIOS

    graph_out = tmp_path / 'graph'
    r = subprocess.run([UAM, 'paper', '--duration', '0.3', '--jobs', '2', '--no-animations',
                        '--out', str(graph_out)], env=_env_without_domain(), capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    graph = json.loads((graph_out / 'metrics.json').read_text())
    assert [(m['scenario'], m['controller']) for m in graph] == \
        [(s, c) for s in SCENARIOS for c in CONTROLLERS]
    for g in graph:
        # batch mode's numbers: those of `uam paper --batch` are these in-process runs of
        # the same configs (test_cli::test_paper_batch_writes_table_and_figures)
        m = Simulation(params.load(params.config_files(ROOT / 'config', g['scenario'],
                                                       g['controller']))).run(0.3)
        for key in ('pos_rmse', 'rot_rmse'):
            # the graph's from its bag (rotations re-read from quaternions), batch's from
            # the simulation: the same flight to the last bits
            assert abs(g[key] - m[key]) <= 1e-12 * abs(m[key]) + 1e-15, (g, m, key)
        bag = graph_out / f"{g['scenario']}-{g['controller']}.mcap"
        assert bag.stat().st_size > 0 and g['bag'] == str(bag)  # where the bag is now
    assert sorted(p.name for p in tmp_path.iterdir()) == ['graph']  # none staged
    page = (graph_out / 'index.html').read_text()
    assert 'href="nominal-stwca.mcap"' in page  # the page links the bags beside it
    # both ran at once: a second run started before the first had finished
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith('uam paper: ')]
    first_done = next(i for i, ln in enumerate(lines) if ' done in ' in ln)
    assert sum('on the node graph' in ln for ln in lines[:first_done]) == 2, lines


def test_more_than_one_run_at_a_time_refuses_a_users_domain_id(tmp_path, domain):
    r = subprocess.run([UAM, 'paper', '--duration', '0.3', '--jobs', '2', '--out',
                        str(tmp_path / 'p')], env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        'uam: error: --jobs 2: runs side by side need a domain id each; unset ROS_DOMAIN_ID '
        '(each run then takes a free one) or use --jobs 1'], r.stderr
    assert not (tmp_path / 'p' / 'metrics.json').exists()
    bad = subprocess.run([UAM, 'paper', '--jobs', '0'], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and "--jobs: 0: must be >= 1" in bad.stderr


def test_a_signal_stops_both_runs_with_no_process_left(tmp_path):
    out = tmp_path / 'p'
    out.mkdir()  # an earlier paper of the same duration, which the run may replace
    (out / 'nominal-stwca.mcap').write_bytes(b'the bag of an earlier paper')
    (out / 'paper.json').write_text('{"duration": 30.0, "mode": "graph"}\n')
    uam = subprocess.Popen([UAM, 'paper', '--duration', '30', '--jobs', '2', '--out', str(out)],
                           env=_env_without_domain(), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        seen: set[int] = set()
        deadline = time.monotonic() + 120
        # both runs' containers and recorders, and both of them ticking (bytes in the bags)
        while time.monotonic() < deadline:
            seen |= _descendants(uam.pid)
            bags = list(tmp_path.glob('p.partial-*/*.mcap'))  # the staging folder's
            if len(seen) >= 4 and len(bags) == 2 and all(b.stat().st_size > 0 for b in bags):
                break
            time.sleep(0.2)
        time.sleep(2.0)
        seen |= _descendants(uam.pid)
        assert len(seen) >= 4, seen
        uam.send_signal(signal.SIGINT)
        _, err = uam.communicate(timeout=60)
    finally:
        if uam.poll() is None:
            os.killpg(uam.pid, signal.SIGKILL)
            uam.wait()
    assert uam.returncode == 130, err
    assert 'interrupted; all nodes stopped' in err
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in seen) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [p for p in seen if _alive(p)], 'processes left behind'
    from uam_tools import bag as bag_mod
    # the folder's paper as it was; the interrupted runs in the staging folder, said
    assert sorted(p.name for p in out.iterdir()) == ['nominal-stwca.mcap', 'paper.json']
    assert (out / 'nominal-stwca.mcap').read_bytes() == b'the bag of an earlier paper'
    staging, = tmp_path.glob('p.partial-*')
    assert f'{out} is as it was; the runs done so far are in {staging}' in err
    bags = sorted(staging.glob('*.mcap'))
    assert len(bags) == 2, bags  # the queued runs never started
    for path in bags:  # each interrupted run closed its bag, marked as not finished
        report = bag_mod.check(path)
        assert report.readable and report.summary_present, (path, report.error)
        assert report.metadata['uam_run_status']['complete'] == 'false'
    assert not (out / 'metrics.json').exists() and not (staging / 'metrics.json').exists()
