"""The linters ROS 2 packages carry (ament_flake8, ament_pep257), run on the covered files.

flake8 and pydocstyle (PEP 257) with the repository's configuration (setup.cfg: line
length 99, the ignored codes listed there with their reasons). Covered: src/uam_core,
scripts/, and the tests and benchmarks (pydocstyle's default match skips test_*.py), less
the files listed in NOT_COVERED, which their owners are cleaning up (docs/contributing.md).
"""

import re
import subprocess
import sys

import pytest

from conftest import ROOT

COVERED = ['src/uam_core', 'scripts', 'tests', 'benchmarks']
# not clean yet (the node runtime's tests and benchmarks, another change's): left out by name
NOT_COVERED = ['test_composed.py', 'test_graph.py', 'test_tick_sync.py', 'test_cdr.py',
               'test_node_sections.py', 'test_record_stream.py', 'test_visual_graph.py',
               'test_graph_recording.py', 'bench_composed.py', 'bench_graph.py', 'bench_wire.py']


def _lint(tool, *args):
    skip = (['--extend-exclude', ','.join(NOT_COVERED)] if tool == 'flake8' else
            ['--match', rf'(?!test_)(?!({"|".join(map(re.escape, NOT_COVERED))})$).*\.py'])
    return subprocess.run([sys.executable, '-m', tool, *skip, *args, *COVERED], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_flake8_is_clean():
    r = _lint('flake8')
    assert r.returncode == 0, r.stdout + r.stderr


def test_pep257_is_clean():
    r = _lint('pydocstyle')
    assert r.returncode == 0, r.stdout + r.stderr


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
