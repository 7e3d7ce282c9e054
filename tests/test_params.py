"""Bad parameter files give one-line errors naming the file and the key (issue 2 item 2)."""

import shutil

import pytest

from uam_core import params
from conftest import CONFIG


def _copy_config(tmp_path):
    dst = tmp_path / 'config'
    shutil.copytree(CONFIG, dst)
    return dst


def _load(cfg, scenario='nominal', controller='stwca'):
    return params.load(params.config_files(cfg, scenario, controller))


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


def test_repository_config_loads_for_every_combination():
    for s in ('nominal', 'uav_force_x', 'tip_mass'):
        for c in ('stwca', 'pid'):
            p = _load(CONFIG, s, c)
            assert p['scenario.name'] == s and p['control.law'] == c


@pytest.mark.parametrize('old,new,key,words', [
    ('mass: 2.0 ', 'mass: "heavy" ', 'uav.mass', 'expected a double'),
    ('mass: 2.0 ', 'mass: 2 ', 'uav.mass', 'integer'),
    ('mass: 2.0 ', 'mass: .nan ', 'uav.mass', 'not finite'),
    ('mass: 2.0 ', 'mass: -2.0 ', 'uav.mass', 'must be > 0'),
    ('inertia: [1.24, 1.24, 2.48]', 'inertia: [1.24, 1.24]', 'uav.inertia', 'expected 3'),
    ('link_length: 0.25', 'link_lenght: 0.25', 'arm.link_lenght', 'unknown parameter'),
    ('rotor_speed_max: 1000.0', 'rotor_speed_max: 1.0e9', 'uav.rotor_speed_max', 'out of range'),
])
def test_bad_value_in_model_file(tmp_path, old, new, key, words):
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'uam.yaml', old, new)
    with pytest.raises(params.ParamError) as err:
        _load(cfg)
    msg = str(err.value)
    assert '\n' not in msg
    assert str(cfg / 'uam.yaml') in msg and key in msg and words in msg


def test_missing_key_names_key_and_expected_file(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'controllers' / 'stwca.yaml', '        q2: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 1440.0, epsilon: 0.01, tau: 0.01}\n', '')
    with pytest.raises(params.ParamError) as err:
        _load(cfg)
    msg = str(err.value)
    assert 'missing key control.stwca.q2.' in msg and 'config/controllers/<law>.yaml' in msg


def test_control_rate_must_divide_physics_rate(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'mission.yaml', 'control: 1000.0', 'control: 300.0')
    with pytest.raises(params.ParamError) as err:
        _load(cfg)
    assert 'rates.control' in str(err.value) and 'mission.yaml' in str(err.value)


def test_bad_choice_and_bad_yaml(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'scenarios' / 'nominal.yaml', 'plant: multibody', 'plant: simulink')
    with pytest.raises(params.ParamError, match=r'nominal.yaml: scenario.plant: .simulink. is not one of'):
        _load(cfg)
    (cfg / 'uam.yaml').write_text('/**:\n  ros__parameters:\n    gravity: [1.0\n')
    with pytest.raises(params.ParamError, match=r'uam.yaml: line \d+ not valid YAML'):
        _load(cfg)


def test_unknown_scenario_lists_choices():
    with pytest.raises(params.ParamError, match='no such scenario "windy".*nominal'):
        params.config_files(CONFIG, 'windy', 'stwca')


def test_cli_reports_bad_file_in_one_line(tmp_path, capsys):
    from uam_tools.cli import main
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'uam.yaml', 'gravity: 9.81', 'gravity: .inf')
    rc = main(['batch', '--config', str(cfg), '--duration', '0.01', '--out', str(tmp_path / 'o.csv')])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count('\n') == 0
    assert err.startswith('uam: error:') and 'gravity' in err and 'not finite' in err


def test_cross_key_checks(tmp_path):
    cfg = _copy_config(tmp_path)
    _edit(cfg / 'uam.yaml', 'rotor_speed_min: 0.0', 'rotor_speed_min: 2000.0')
    with pytest.raises(params.ParamError, match='uam.yaml: uav.rotor_speed_min: 2000.0 is above'):
        _load(cfg)
    cfg = _copy_config(tmp_path / 'b')
    _edit(cfg / 'uam.yaml', 'link_inertia_joint: 0.0021', 'link_inertia_joint: 0.001')
    with pytest.raises(params.ParamError, match='arm.link_inertia_joint: 0.001 must exceed'):
        _load(cfg)


def test_file_level_errors_name_the_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    files = params.config_files(CONFIG, 'nominal', 'stwca')
    bad.write_bytes(bytes(range(128, 256)))
    with pytest.raises(params.ParamError, match=r'bad.yaml: not UTF-8 text'):
        params.load([*files, bad])
    bad.write_text('/**:\n  ros__parameters:\n    gravity: 9.81\n    gravity: 9.0\n')
    with pytest.raises(params.ParamError, match=r"bad.yaml: line 4 not valid YAML \(duplicate key 'gravity'\)"):
        params.load([*files, bad])
    bad.write_text('quad_controler:\n  ros__parameters:\n    gravity: 9.0\n')  # sic
    with pytest.raises(params.ParamError, match=r'bad.yaml: quad_controler: unknown node'):
        params.load([*files, bad])


def test_yaml_merge_keys_and_ros_section_names_are_accepted(tmp_path):
    f = tmp_path / 'ok.yaml'
    f.write_text('/**/clik_node:\n  ros__parameters:\n    helix:\n      <<: {period: 9.0, radius: 0.3}\n'
                 '      radius: 0.4\n/ns/quad_controller:\n  ros__parameters: {}\n')
    assert params.read_yaml_params(f, 'clik_node') == {'helix.period': (9.0, str(f)),
                                                       'helix.radius': (0.4, str(f))}
    assert params.read_yaml_params(f, 'sim_node') == {}
    f.write_text('/**:\n  ros__parameters:\n    helix.period: 9.0\n    helix: {period: 8.0}\n')
    with pytest.raises(params.ParamError, match=r'ok.yaml: /\*\*: helix.period: given twice'):
        params.read_yaml_params(f)
