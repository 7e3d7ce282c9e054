"""Mistakes a new user made, each refused with one line that says what is wrong and where.

Found by using the project as a new user would (the review of 2026-12-17): a group's name
given a value, a path where a scenario name goes, a file where the paper's folder goes.
The parameter checks are called directly (no interpreter start); the paper's refusal as
`uam paper` runs it.
"""

import pytest

from conftest import CONFIG

from uam_core import params
from uam_tools import paper


def test_a_group_given_a_value_is_named_as_a_group(tmp_path):
    f = tmp_path / 'extra.yaml'
    f.write_text('/**:\n  ros__parameters:\n    helix: 5.0\n')
    files = params.config_files(CONFIG, 'nominal', 'stwca') + [f]
    with pytest.raises(params.ParamError) as err:
        params.load(files)
    line = str(err.value)
    assert line.startswith(f'{f}: helix: a group of parameters (helix.')
    assert line.endswith('not a value') and '\n' not in line
    # a key that is no group's name is still an unknown parameter
    f.write_text('/**:\n  ros__parameters:\n    helx: 5.0\n')
    with pytest.raises(params.ParamError, match=r'helx: unknown parameter$'):
        params.load(params.config_files(CONFIG, 'nominal', 'stwca') + [f])


@pytest.mark.parametrize('kind, name', [('scenario', '../uam'), ('scenario', 'a/b'),
                                        ('controller', ''), ('controller', '..'),
                                        ('trajectory', '/etc/passwd')])
def test_a_path_where_a_name_goes_is_refused(kind, name):
    names = {'scenario': 'nominal', 'controller': 'stwca', 'trajectory': None, kind: name}
    with pytest.raises(params.ParamError) as err:
        params.config_files(CONFIG, names['scenario'], names['controller'],
                            names['trajectory'])
    assert str(err.value).startswith(f'{kind} {name!r}: a file name of ')
    assert str(err.value).endswith('without .yaml, not a path')


def test_the_names_of_the_shipped_files_still_load():
    for scenario in ('nominal', 'uav_force_x', 'tip_mass'):
        files = params.config_files(CONFIG, scenario, 'pid', 'lemniscate')
        assert all(f.is_file() for f in files)


def test_the_paper_refuses_a_file_as_its_folder(tmp_path):
    f = tmp_path / 'table.csv'
    f.write_text('x\n')
    with pytest.raises(ValueError, match=r'^--out .*table\.csv: not a folder'):
        paper.claim_out_dir(f, None, 'batch', False)
    assert f.read_text() == 'x\n'  # nothing replaced
