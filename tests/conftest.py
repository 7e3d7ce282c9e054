"""Shared fixtures: the repository's config files loaded for a scenario and controller, and
a ROS_DOMAIN_ID of the test's own."""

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
    from uam_core import params

    def _load(scenario='nominal', controller='stwca', **overrides):
        p = params.load(params.config_files(CONFIG, scenario, controller))
        p.update(overrides)
        return p
    return _load


@pytest.fixture
def domain():
    """A ROS_DOMAIN_ID no other run on this machine holds while the test runs (the lock
    files of uam_tools.graph.allocate_domain_id, which `uam run` uses too)."""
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
