"""Shared fixtures of the tests.

The repository's config files loaded for a scenario and controller, and a ROS_DOMAIN_ID of
the test's own.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for pkg in ('uam_core', 'uam_runtime', 'uam_tools'):
    path = str(ROOT / 'src' / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

# Any test that starts ROS processes inherits loopback-only discovery (docs/design.md section 4).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

CONFIG = ROOT / 'config'


@pytest.fixture
def load():
    """Return a loader of the repository's parameters: (scenario, controller, overrides)."""
    from uam_core import params

    def _load(scenario='nominal', controller='stwca', **overrides):
        p = params.load(params.config_files(CONFIG, scenario, controller))
        p.update(overrides)
        return p
    return _load


@pytest.fixture
def domain():
    """Yield a ROS_DOMAIN_ID no other run on this machine holds while the test runs.

    The lock files of uam_tools.graph.allocate_domain_id, which `uam run` uses too.
    """
    from uam_tools import graph

    with graph.allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture(autouse=True)
def _no_traceback_request(monkeypatch):
    """Every test starts without UAM_DEBUG / UAM_TRACEBACK and leaves neither behind.

    With either set, the places that print a one-line error re-raise instead
    (uam_core.debug), so the one-line-error tests would fail: under a caller's
    ``UAM_DEBUG=1``, or after a test whose code called ``debug.request()`` (``uam --debug``
    in process), which sets ``os.environ`` itself. ``setenv`` first records the variable's
    state before the test (set or absent), which the teardown restores whatever the test did.
    """
    for name in ('UAM_DEBUG', 'UAM_TRACEBACK'):
        monkeypatch.setenv(name, '')
        monkeypatch.delenv(name)


# Tests that run against the wall clock: a real-time pace, latencies, a stall or an exit
# measured in wall time. Under pytest-xdist (scripts/test.sh: -n 2 --dist loadgroup) they
# form one group, which one worker runs one after another, and each runs alone: while it
# runs, the other worker starts no test (pytest_runtest_protocol below). Prefixes of node
# ids under tests/ (a parametrized test's cases all match). Not among them: the tests of
# an exit after a signal (test_composed), whose 20 s bound is a hang guard, not a figure
# (the 2 s target is bench_composed.py's): alone, their eight runs left a worker idle for
# about a minute of the suite.
WALL_CLOCK_TESTS = (
    'test_graph.py::test_realtime_mode_latency_and_stale_failsafe',
    'test_composed.py::test_realtime_composed_run_at_1khz_reports_its_latencies',
    'test_run_status.py::test_a_run_that_cannot_hold_its_pace_exits_1_and_its_bag_says_so',
    'test_run_status.py::test_a_recorder_stalled_past_the_end_makes_the_run_degraded',
    # the live view's runs (its two refusals, which start no run, are not among them)
    'test_live_view.py::test_a_foxglove_client_gets_tf_while_the_run_goes_on',
    'test_live_view.py::test_a_composed_bag_holds_tf_that_follows_the_odometry',
    'test_live_view.py::test_replay_streams_a_graph_bag_to_the_view_tf_included',
)


def _wall_clock(item) -> bool:
    return item.nodeid.removeprefix('tests/').startswith(WALL_CLOCK_TESTS)


def _shared_fixture_file(item) -> str | None:
    """Return the test file of a module-scoped fixture the test uses, else None.

    Such a fixture (a recorded run, a bag, a batch of flights) is built once per process
    that runs a test of it: its tests stay on one xdist worker, or both would build it.
    """
    info = getattr(item, '_fixtureinfo', None)  # pytest's own record of the test's fixtures
    for defs in (info.name2fixturedefs.values() if info else ()):
        if defs and defs[-1].scope in ('module', 'package'):
            return item.nodeid.split('::')[0]
    return None


def pytest_configure(config):
    """Declare xdist's group mark, used below also when pytest-xdist is not loaded."""
    config.addinivalue_line('markers', 'xdist_group(name): run on one pytest-xdist worker')


def _groups_file(run: str, worker: str) -> Path:
    """The file in which a worker leaves its tests' groups for the scheduler (one run)."""
    import tempfile
    return Path(tempfile.gettempdir()) / f'uam-tests-{run}-{worker}.groups.json'


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Group tests for ``--dist loadgroup`` (pytest-xdist); a no-op without xdist.

    The wall-clock tests form one group; the tests of a module-scoped fixture one per file.
    Each worker writes {node id: group} to a file for _GroupScheduling below: pytest-xdist
    3.8 marks a group by renaming the item (``item._nodeid``), which pytest 9 no longer
    reads, so its own loadgroup split the groups across the workers (each built the
    fixtures of test_implicit_stw and test_reproduction, 7 min of runs each).
    """
    groups = {}
    for item in items:
        name = 'wall_clock' if _wall_clock(item) else _shared_fixture_file(item)
        if name is not None:
            item.add_marker(pytest.mark.xdist_group(name))
            groups[item.nodeid] = name
    if os.environ.get('PYTEST_XDIST_WORKER'):
        # The groups first: they are the suite's long units (a module fixture's runs, up to
        # 40 s; the wall-clock tests, which run alone). xdist's load-by-scope hands out the
        # first quarter of the units round-robin and the rest as workers free up, so groups
        # at the end of the order left one worker idle while the other finished a group.
        # (The same order in every worker: xdist requires one collection.)
        items.sort(key=lambda item: item.nodeid not in groups)
    run, worker = os.environ.get('PYTEST_XDIST_TESTRUNUID'), os.environ.get('PYTEST_XDIST_WORKER')
    if run and worker:
        path = _groups_file(run, worker)
        part = path.with_suffix('.part')
        part.write_text(json.dumps(groups))
        part.replace(path)  # whole, or not there


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """Under ``--dist loadgroup``, schedule by the groups the workers wrote (see above)."""
    if config.getvalue('dist') != 'loadgroup':
        return None
    from xdist.scheduler import LoadScopeScheduling

    class _GroupScheduling(LoadScopeScheduling):
        """pytest-xdist's load-by-scope, a scope being a group, else the test alone."""

        groups: dict = {}

        def _split_scope(self, nodeid):
            return self.groups.get(nodeid, nodeid)

        def schedule(self):
            if self.collection is None and self.collection_is_completed:
                node = next(iter(self.registered_collections))
                path = _groups_file(node.workerinput['testrunuid'],
                                    node.workerinput['workerid'])
                self.groups = json.loads(path.read_text())
                for other in self.registered_collections:
                    _groups_file(other.workerinput['testrunuid'],
                                 other.workerinput['workerid']).unlink(missing_ok=True)
            super().schedule()
    return _GroupScheduling(config, log)


@pytest.fixture(scope='session', autouse=True)
def _worker_domain():
    """Under pytest-xdist, give each worker a ROS_DOMAIN_ID of its own for the whole session.

    A test that starts nodes without the ``domain`` fixture runs them in the domain of the
    environment (the ROS_DOMAIN_ID .ci/run and scripts/env.sh export); two workers would
    share it. Each worker holds a lease (uam_tools.domains: a lock file, so the ``domain``
    fixture's ids never meet it) and exports it. Without xdist nothing changes.
    """
    if not os.environ.get('PYTEST_XDIST_WORKER'):
        yield None
        return
    from uam_tools.domains import allocate_domain_id

    before = os.environ.get('ROS_DOMAIN_ID')
    with allocate_domain_id() as lease:
        os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
        yield lease.domain_id
    if before is None:
        os.environ.pop('ROS_DOMAIN_ID', None)
    else:
        os.environ['ROS_DOMAIN_ID'] = before


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under pytest-xdist, run each wall-clock test alone (WALL_CLOCK_TESTS).

    Every test of the run's workers holds a lock file while it runs, setup (a module
    fixture's runs included) to teardown: a wall-clock test exclusively, any other shared.
    So a wall-clock test starts once the other worker's test is done, and the other worker
    starts its next one after it. Without xdist (one process) nothing is locked.
    """
    run = os.environ.get('PYTEST_XDIST_TESTRUNUID')  # the same in all workers of one run
    if not run:
        return (yield)
    import fcntl
    import tempfile

    path = Path(tempfile.gettempdir()) / f'uam-tests-{run}.lock'
    with open(path, 'a') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX if _wall_clock(item) else fcntl.LOCK_SH)
        try:
            return (yield)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
