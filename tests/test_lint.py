"""The linters ROS 2 packages carry (ament_flake8, ament_pep257), run on the whole tree.

flake8 and pydocstyle (PEP 257) with the repository's configuration (setup.cfg: line
length 99, the ignored codes listed there with their reasons), on every Python file of
src/, scripts/, benchmarks/ and tests/ (docs/contributing.md). Test files are held to
PEP 257's form (summary line, blank line, closing quotes) but, as ament_pep257 does by
default, not to a docstring on every test function: a test's name says what it checks.
"""

import subprocess
import sys

import pytest

from conftest import ROOT

TREE = ['src', 'scripts', 'benchmarks', 'tests']
# what ament_pep257 leaves out by default: the missing-docstring codes (tests only here)
TESTS_IGNORE = 'D100,D101,D102,D103,D104,D105,D106,D107'


def _run(tool, *args):
    return subprocess.run([sys.executable, '-m', tool, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def _lint(tool):
    if tool == 'flake8':
        return _run('flake8', *TREE)
    code = _run('pydocstyle', '--match', r'(?!test_|conftest).*\.py', *TREE)
    tests = _run('pydocstyle', '--match', r'(test_.*|conftest)\.py',
                 f'--add-ignore={TESTS_IGNORE}', 'tests')
    return subprocess.CompletedProcess(code.args, code.returncode or tests.returncode,
                                       code.stdout + tests.stdout, code.stderr + tests.stderr)


def test_flake8_is_clean():
    r = _lint('flake8')
    assert r.returncode == 0, r.stdout + r.stderr


def test_pep257_is_clean():
    r = _lint('pydocstyle')
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_test_file_is_held_to_pep257_form(tmp_path):
    """A test docstring whose summary runs on is flagged, a test without one is not."""
    bad = tmp_path / 'test_bad.py'
    bad.write_text('"""Tests."""\n\n\ndef test_a():\n    """It checks\n    a thing"""\n\n\n'
                   'def test_b():\n    pass\n')
    r = _run('pydocstyle', '--match', r'test_.*\.py', f'--add-ignore={TESTS_IGNORE}',
             str(tmp_path))
    assert r.returncode != 0 and 'D205' in r.stdout and '`test_b`' not in r.stdout, r.stdout


@pytest.mark.parametrize('tool,code,text', [
    ('flake8', 'E501', 'x = 1  # ' + 'long ' * 30 + '\n'),
    ('flake8', 'F401', 'import os\n'),
    ('pydocstyle', 'D103', '"""A module."""\n\n\ndef public(x):\n    return x\n'),
])
def test_the_configured_linters_catch_a_violation(tmp_path, tool, code, text):
    """The same tools and configuration flag a file that breaks them."""
    bad = tmp_path / 'bad.py'
    bad.write_text(text)
    config = ['--config', str(ROOT / 'setup.cfg')]
    r = subprocess.run([sys.executable, '-m', tool, *config, str(bad)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and code in r.stdout, r.stdout + r.stderr
