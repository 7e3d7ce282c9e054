"""Tests of tracebacks on request: UAM_DEBUG=1 turns one-line errors into tracebacks.

Tracebacks on request: UAM_DEBUG=1 (UAM_TRACEBACK=1, `uam --debug`) turns the one-line
errors of the command line and of the node processes into the full traceback.
"""

import os
import subprocess
import sys

import pytest

from conftest import ROOT

PATH = f'{ROOT}/src/uam_core:{ROOT}/src/uam_runtime:{ROOT}/src/uam_tools'


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ('UAM_DEBUG', 'UAM_TRACEBACK')}
    env.update(PYTHONPATH=PATH, **extra)
    return env


def uam(*args, **extra):
    return subprocess.run([sys.executable, '-m', 'uam_tools.entry', *args], cwd=ROOT,
                          capture_output=True, text=True, env=_env(**extra), timeout=300)


def test_a_bad_config_is_one_line_without_debug(tmp_path):
    r = uam('batch', '--config', str(tmp_path / 'nowhere'))
    assert r.returncode == 2
    assert r.stderr.count('\n') == 1 and r.stderr.startswith('uam: error: ')
    assert 'Traceback' not in r.stderr


@pytest.mark.parametrize('how', [('UAM_DEBUG', '1'), ('UAM_TRACEBACK', '1'), '--debug'])
def test_debug_re_raises_with_the_traceback(tmp_path, how):
    args = ['batch', '--config', str(tmp_path / 'nowhere')]
    if how == '--debug':
        r = uam('--debug', *args)
    else:
        r = uam(*args, **{how[0]: how[1]})
    assert r.returncode == 1  # an uncaught exception, as Python ends on one
    assert 'Traceback (most recent call last)' in r.stderr
    assert 'ParamError' in r.stderr and 'not a config folder' in r.stderr
    # the frame that raised it is in the traceback (uam_core.params.config_files)
    assert 'in config_files' in r.stderr


def test_uam_debug_zero_is_off(tmp_path):
    r = uam('batch', '--config', str(tmp_path / 'nowhere'), UAM_DEBUG='0')
    assert r.returncode == 2 and 'Traceback' not in r.stderr


def test_reraise_shows_what_from_none_hid(monkeypatch):
    from uam_core import debug

    def fail():
        try:
            {}['uav.mass']
        except KeyError:
            raise ValueError('bad configuration') from None

    monkeypatch.delenv('UAM_TRACEBACK', raising=False)
    monkeypatch.delenv('UAM_DEBUG', raising=False)
    try:
        fail()
    except ValueError as exc:
        debug.reraise(exc)  # not requested: returns
        assert exc.__suppress_context__
    monkeypatch.setenv('UAM_DEBUG', '1')
    with pytest.raises(ValueError) as info:
        try:
            fail()
        except ValueError as exc:
            debug.reraise(exc)
    assert not info.value.__suppress_context__
    assert isinstance(info.value.__context__, KeyError)


NODE = '''
import sys
from uam_runtime.process import run_nodes


class Broken:
    node_name = 'broken_node'

    def __init__(self):
        raise KeyError('uav.mass')


sys.exit(run_nodes([Broken], ['broken'], label='broken'))
'''


@pytest.mark.parametrize('env,traceback', [({}, False), ({'UAM_DEBUG': '1'}, True),
                                           ({'UAM_TRACEBACK': '1'}, True)])
def test_node_processes_honour_uam_debug(domain, env, traceback):
    r = subprocess.run([sys.executable, '-c', NODE], cwd=ROOT, capture_output=True, text=True,
                       env=_env(ROS_DOMAIN_ID=str(domain), **env), timeout=120)
    assert r.returncode == 2, r.stderr
    assert "broken_node: cannot start: 'uav.mass'" in r.stderr.splitlines()[-1]
    assert ('Traceback (most recent call last)' in r.stderr) is traceback
    if traceback:
        assert 'in __init__' in r.stderr and "KeyError: 'uav.mass'" in r.stderr
