"""Tests of the container's start-up errors: one line, or the traceback under UAM_DEBUG=1.

``uam_container`` refuses an unknown node or bad ``--ros-args`` before any node starts, in
one line on stderr; with ``UAM_DEBUG=1`` the same error is re-raised (uam_core.debug), so
whoever debugs it sees where it came from.
"""

import subprocess
import sys

import pytest

from conftest import ROOT
from uam_tools.processes import node_environment

CASES = {
    'unknown node': (['--nodes', 'nosuch'], 'unknown node nosuch', 'StartupError'),
    'bad ros-args': (['--ros-args', '--no-such-flag'], '--no-such-flag', 'Traceback'),
}


def _container(args, domain, **extra):
    env = node_environment(domain)
    env.update(extra)
    return subprocess.run([sys.executable, '-m', 'uam_runtime.container', *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('case', sorted(CASES))
def test_a_container_startup_error_is_one_line_without_debug(case, domain):
    args, text, _ = CASES[case]
    r = _container(args, domain)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count('\n') == 1 and r.stderr.startswith('uam_container: '), r.stderr
    assert text in r.stderr and 'Traceback' not in r.stderr, r.stderr


@pytest.mark.parametrize('case', sorted(CASES))
def test_a_container_startup_error_is_a_traceback_under_uam_debug(case, domain):
    args, text, kind = CASES[case]
    r = _container(args, domain, UAM_DEBUG='1')
    assert r.returncode != 0, r.stderr
    assert 'Traceback (most recent call last)' in r.stderr and kind in r.stderr, r.stderr
    assert 'container.py' in r.stderr, r.stderr
