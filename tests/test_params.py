"""Bad parameter files give one-line errors naming the file and the key (issue 2 item 2)."""

import os
import shutil
import sys

import pytest

from uam_core import param_files, params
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
    _edit(cfg / 'controllers' / 'stwca.yaml',
          '        q2: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 1440.0, epsilon: 0.01, '
          'tau: 0.01}\n', '')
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
    with pytest.raises(params.ParamError,
                       match=r'nominal.yaml: scenario.plant: .simulink. is not one of'):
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
    rc = main(['batch', '--config', str(cfg), '--duration', '0.01',
               '--out', str(tmp_path / 'o.csv')])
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
    with pytest.raises(params.ParamError,
                       match=r"bad.yaml: line 4 not valid YAML \(duplicate key 'gravity'\)"):
        params.load([*files, bad])
    bad.write_text('quad_controler:\n  ros__parameters:\n    gravity: 9.0\n')  # sic
    with pytest.raises(params.ParamError, match=r'bad.yaml: quad_controler: unknown node'):
        params.load([*files, bad])


def test_yaml_merge_keys_and_ros_section_names_are_accepted(tmp_path):
    f = tmp_path / 'ok.yaml'
    f.write_text('/**/clik_node:\n  ros__parameters:\n    helix:\n'
                 '      <<: {period: 9.0, radius: 0.3}\n'
                 '      radius: 0.4\n/ns/quad_controller:\n  ros__parameters: {}\n')
    assert params.read_yaml_params(f, 'clik_node') == {'helix.period': (9.0, str(f)),
                                                       'helix.radius': (0.4, str(f))}
    assert params.read_yaml_params(f, 'sim_node') == {}
    f.write_text('/**:\n  ros__parameters:\n    helix.period: 9.0\n    helix: {period: 8.0}\n')
    with pytest.raises(params.ParamError, match=r'ok.yaml: /\*\*: helix.period: given twice'):
        params.read_yaml_params(f)


# --- the schema itself: what every node declares (ranges refuse values; issue 14) ---------

def test_spec_helpers_build_the_declared_kinds():
    assert params.double('d') == params.Spec('double', 'd', None, None, home='', positive=False)
    assert params.double('d', 1.0, 2.0, 'h', True) == params.Spec('double', 'd', 1.0, 2.0,
                                                                  home='h', positive=True)
    assert params.array('a', 3) == params.Spec('double_array', 'a', None, None, size=3, home='')
    assert params.array('a', 2, -1.0, 1.0, 'h') == params.Spec('double_array', 'a', -1.0, 1.0,
                                                               size=2, home='h')


def test_control_schema_ranges_and_homes():
    specs = params._control_specs()
    assert specs == params.CONTROL_SPECS
    home = 'config/controllers/<law>.yaml'
    assert all(s.home == home for s in specs.values())
    assert specs['control.law'].choices == ('stwca', 'pid', 'implicit_stw')
    assert specs['control.stwca.discretisation'].choices == ('explicit', 'implicit')
    arf = specs['control.attitude_reference_filter']
    assert (arf.kind, arf.low, arf.high) == ('double', 0.0, 10.0)
    loops = params.QUAD_LOOPS + params.ARM_LOOPS
    expected = {'control.law', 'control.attitude_reference_filter', 'control.stwca.gain_floor',
                'control.stwca.gain_ceiling', 'control.stwca.discretisation',
                'control.mass_model', 'control.thrust_filter', 'control.pid.feedforward'}
    expected |= {f'control.outer.{a}.{g}' for a in 'xy' for g in ('kp', 'ki', 'kd')}
    expected |= {f'control.pid.{lp}.{g}' for lp in loops for g in ('kp', 'ki', 'kd')}
    expected |= {f'control.stwca.{lp}.{g}' for lp in loops
                 for g in ('lambda', 'k1_0', 'k2_0', 'alpha', 'epsilon', 'tau')}
    expected |= {f'control.implicit_stw.{lp}.{g}' for lp in loops  # issue 11's own law
                 for g in ('lambda', 'horizon', 'k1_0', 'k1_min', 'k1_max', 'rate', 'band',
                           'epsilon', 'beta_0')}
    assert set(specs) == expected
    ranges = {'kp': (0.0, 1e5), 'ki': (0.0, 1e5), 'kd': (0.0, 1e5), 'lambda': (0.0, 1e5),
              'k1_0': (0.0, 1e6), 'k2_0': (0.0, 1e6), 'alpha': (0.0, 1e7),
              'epsilon': (0.0, 1e3), 'tau': (0.0, 10.0), 'gain_floor': (0.0, 1e6),
              'gain_ceiling': (0.0, 1e7)}
    for key, s in specs.items():
        leaf = key.rsplit('.', 1)[-1]
        if leaf in ranges:
            assert s.kind == 'double' and (s.low, s.high) == ranges[leaf], key
            assert s.positive == (leaf in ('lambda', 'epsilon')), key
            parts = key.split('.')
            assert parts[-2] in s.description or leaf in ('gain_floor', 'gain_ceiling'), key
    for lp in loops:
        assert '(eq. 25)' in specs[f'control.stwca.{lp}.lambda'].description
        assert '(eqs. 38-39)' in specs[f'control.stwca.{lp}.alpha'].description
        assert '(eq. 40)' in specs[f'control.stwca.{lp}.tau'].description
        assert 'Table I' in specs[f'control.pid.{lp}.kp'].description
    assert '(eqs. 23-24)' in specs['control.outer.x.kd'].description


def test_active_specs_keep_only_the_selected_law():
    a = params.active_specs(params.ALL_SPECS, 'pid')
    assert 'control.pid.z.kp' in a and not any(k.startswith('control.stwca.') for k in a)
    a = params.active_specs(params.ALL_SPECS, 'stwca')
    assert 'control.stwca.z.alpha' in a and not any(k.startswith('control.pid.') for k in a)
    for law in (None, 'lqr'):
        a = params.active_specs(params.ALL_SPECS, law)
        assert not any(k.startswith(('control.pid.', 'control.stwca.')) for k in a)
        assert 'control.law' in a and 'gravity' in a


@pytest.mark.parametrize('name,node', [('/**', None), ('**', None), ('/*', None), ('/', None),
                                       ('sim_node', 'sim_node'), ('/sim_node', 'sim_node'),
                                       ('/**/clik_node', 'clik_node'),
                                       ('/ns/a/recorder/', 'recorder')])
def test_section_names(name, node):
    assert params._section(name) == node


def test_file_errors_say_what(tmp_path):
    with pytest.raises(params.ParamError, match=r'nope.yaml: file not found$'):
        params.read_yaml_params(tmp_path / 'nope.yaml')
    with pytest.raises(params.ParamError, match=r': not a regular file \(a folder\)$'):
        params.read_yaml_params(tmp_path)
    f = tmp_path / 'f.yaml'
    for text, words in (('- 1\n- 2\n', 'expected a mapping of node names to ros__parameters'),
                        ('/**:\n  params: {}\n', '/**: expected a "ros__parameters" mapping'),
                        ('/**: 3\n', '/**: expected a "ros__parameters" mapping'),
                        ('/**:\n  ros__parameters: 3\n',
                         '/**.ros__parameters: expected a mapping'),
                        ('a: [1, 2\n', 'line 2 not valid YAML'),
                        ('foo:\n  ros__parameters: {}\n',
                         'foo: unknown node (expected /** or one of sim_node, clik_node, '
                         'quad_controller, arm_controller, recorder)')):
        f.write_text(text)
        with pytest.raises(params.ParamError) as err:
            params.read_yaml_params(f)
        assert str(err.value).startswith(f'{f}:') and words in str(err.value), str(err.value)


def test_node_sections_apply_to_their_node_only(tmp_path):
    f = tmp_path / 'f.yaml'
    f.write_text('/**:\n  ros__parameters:\n    gravity: 9.0\n'
                 'sim_node:\n  ros__parameters:\n    scenario:\n      uav_force_start: 1.0\n'
                 'clik_node:\n  ros__parameters:\n    helix:\n      radius: 0.25\n')
    assert params.read_yaml_params(f, 'sim_node')['scenario.uav_force_start'] == (1.0, str(f))
    assert 'helix.radius' not in params.read_yaml_params(f, 'sim_node')
    assert params.read_yaml_params(f, 'clik_node')['helix.radius'] == (0.25, str(f))
    assert params.read_yaml_params(f, 'quad_controller')['gravity'] == (9.0, str(f))
    files = list(params.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    assert params.load(files, node_name='sim_node')['scenario.uav_force_start'] == 1.0
    assert params.load(files, node_name='arm_controller')['gravity'] == 9.0
    # a key several nodes read may not differ between them (tests/test_node_sections.py)
    f.write_text('sim_node:\n  ros__parameters:\n    gravity: 1.0\n')
    with pytest.raises(params.ParamError, match='gravity is read by'):
        params.read_yaml_params(f, 'sim_node')


def test_merge_keys_do_not_stop_the_duplicate_check(tmp_path):
    f = tmp_path / 'f.yaml'
    f.write_text('base: &b {x: 1.0}\n/**:\n  ros__parameters:\n    helix:\n      <<: *b\n'
                 '      radius: 0.5\n      radius: 0.6\n')
    with pytest.raises(params.ParamError, match="duplicate key 'radius'"):
        params.read_yaml_params(f)
    f.write_text('/**:\n  ros__parameters:\n    helix:\n      ? [1, 2]\n      : 3\n')
    with pytest.raises(params.ParamError, match='not valid YAML'):
        params.read_yaml_params(f)


def test_value_checks_say_what(tmp_path):
    s = params.ALL_SPECS
    cases = [('scenario.name', 3, 'scenario.name: expected a string, got 3'),
             ('control.law', 'lqr', "control.law: 'lqr' is not one of stwca, pid"),
             ('uav.inertia', 1.0, 'uav.inertia: expected a list of 3 doubles, got 1.0'),
             ('uav.inertia', [1.0, 2.0], 'uav.inertia: expected 3 values, got 2'),
             ('uav.inertia', [1.0, 2.0, -1.0], 'uav.inertia[2]: value -1.0 is out of range'),
             ('uav.mass', 0.0, 'uav.mass: value 0.0 must be > 0'),
             ('uav.mass', True, 'uav.mass: expected a double, got True'),
             ('gravity', 100.5, 'gravity: value 100.5 is out of range [0.0, 100.0]'),
             ('gravity', -0.5, 'gravity: value -0.5 is out of range [0.0, 100.0]')]
    for key, value, words in cases:
        with pytest.raises(params.ParamError) as err:
            params.check_value(key, value, s[key])
        assert str(err.value).startswith(words), (key, str(err.value))
    assert params.check_value('uav.inertia', [1.0, 2.0, 3.0], s['uav.inertia']) == (1.0, 2.0, 3.0)
    assert params.check_value('gravity', 0.0, s['gravity']) == 0.0  # bounds are inclusive
    assert params.check_value('gravity', 100.0, s['gravity']) == 100.0
    free = params.Spec('double', 'no bounds')
    assert params.check_value('x', -1e300, free) == -1e300
    with pytest.raises(AssertionError, match='blob'):
        params.check_value('x', 1.0, params.Spec('blob', ''))


def test_load_checks_the_law_and_names_its_file(tmp_path):
    f = tmp_path / 'law.yaml'
    f.write_text('/**:\n  ros__parameters:\n    control:\n      law: lqr\n')
    files = list(params.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    with pytest.raises(params.ParamError) as err:
        params.load(files)
    assert str(err.value) == f"{f}: control.law: 'lqr' is not one of stwca, pid, implicit_stw"
    # a schema without control.law (a node's own) does not check it
    p = params.load(files, specs=params.MODEL_SPECS, strict_unknown=False)
    assert set(p) == set(params.MODEL_SPECS)
    # the other law's gains in a file are skipped, not unknown, and do not stop the others
    other = tmp_path / 'other.yaml'
    other.write_text('/**:\n  ros__parameters:\n    control:\n      pid:\n'
                     '        z: {kp: 1.0}\n    gravity: 9.0\n')
    p = params.load(list(params.config_files(CONFIG, 'nominal', 'stwca')) + [other])
    assert 'control.pid.z.kp' not in p and p['gravity'] == 9.0
    first = tmp_path / 'first.yaml'  # the inactive key before all the others
    first.write_text('/**:\n  ros__parameters:\n    control:\n      pid:\n        z: {kp: 1.0}\n')
    p = params.load([first, *params.config_files(CONFIG, 'nominal', 'stwca')])
    assert p['gravity'] == 9.81 and 'control.pid.z.kp' not in p
    with pytest.raises(params.ParamError, match='missing key gravity'):
        params.load([params.config_files(CONFIG, 'nominal', 'stwca')[1]], specs=params.MODEL_SPECS,
                    strict_unknown=False)
    with pytest.raises(params.ParamError, match=r'^\(no files\): missing key'):
        params.load([], specs=params.MODEL_SPECS)


def test_consistency_and_rates_messages():
    with pytest.raises(params.ParamError) as err:
        params.check_consistency({'uav.rotor_speed_min': 900.0, 'uav.rotor_speed_max': 800.0})
    assert str(err.value) == 'uav.rotor_speed_min: 900.0 is above uav.rotor_speed_max 800.0'
    with pytest.raises(params.ParamError) as err:
        params.check_consistency({'arm.link_inertia_joint': 0.0015, 'arm.link_mass': 0.1,
                                  'arm.link_length': 0.25},
                                 {'arm.link_inertia_joint': (0.0015, 'u.yaml')})
    assert str(err.value).startswith(
        'u.yaml: arm.link_inertia_joint: 0.0015 must exceed m (L/2)^2 = 0.0015625')
    params.check_consistency({'uav.rotor_speed_min': 800.0, 'uav.rotor_speed_max': 800.0,
                              'arm.link_inertia_joint': 0.0021, 'arm.link_mass': 0.1,
                              'arm.link_length': 0.25})
    params.check_consistency({})
    with pytest.raises(params.ParamError) as err:
        params.check_rates({'rates.physics': 1000.0, 'rates.control': 300.0},
                           {'rates.control': (300.0, 'm.yaml')})
    assert str(err.value) == ('m.yaml: rates.control: 300.0 Hz does not divide rates.physics '
                              '1000.0 Hz into whole steps')
    with pytest.raises(params.ParamError) as err:
        params.check_rates({'rates.physics': 1000.0, 'rates.control': 300.0})
    assert str(err.value).startswith('rates.control: 300.0 Hz')  # no file known
    params.check_rates({'rates.physics': 1000.0})
    assert params.substeps(10.0, 1.0000000005) == 10  # 5e-9 off: within 1e-9 of the ratio
    assert params.substeps(1000.0, 250.0) == 4 and params.substeps(1000.0, 1000.0) == 1
    assert params.substeps(1000.0, 2000.0) is None and params.substeps(1000.0, 300.0) is None
    assert params.substeps(3.0, 1.0000000001) == 3  # within rounding of a whole number


def test_config_files_order_and_errors(tmp_path):
    files = params.config_files(CONFIG, 'tip_mass', 'pid')
    assert [f.relative_to(CONFIG).as_posix() for f in files] == [
        'uam.yaml', 'mission.yaml', 'controllers/pid.yaml', 'scenarios/tip_mass.yaml']
    with pytest.raises(params.ParamError, match=r'not a config folder \(no uam.yaml in it\)'):
        params.config_files(tmp_path, 'nominal', 'pid')
    with pytest.raises(params.ParamError) as err:
        params.config_files(CONFIG, 'nominal', 'lqr')
    assert str(err.value).endswith('no such controller "lqr" (choices: implicit_stw, pid, stwca)')
    with pytest.raises(params.ParamError) as err:
        params.config_files(CONFIG, 'storm', 'pid')
    assert str(err.value).endswith(
        'no such scenario "storm" (choices: nominal, tip_mass, uav_force_x)')


def test_a_node_names_where_a_refused_value_came_from(tmp_path, monkeypatch):
    """A `-p` override is named as such; otherwise the last --params-file that set the key."""
    from uam_runtime import parameters
    first, second = tmp_path / 'a.yaml', tmp_path / 'b.yaml'
    first.write_text('/**:\n  ros__parameters:\n    clik:\n      damping: 0.1\n')
    second.write_text('clik_node:\n  ros__parameters:\n    clik:\n      damping: 0.2\n')
    files = ['--ros-args', '--params-file', str(first), '--params-file', str(second)]
    monkeypatch.setattr(sys, 'argv', ['clik_node', *files])
    assert parameters._from_file('clik_node', 'clik.damping') == f' (from {second})'
    assert parameters._from_file('sim_node', 'clik.damping') == f' (from {first})'
    assert parameters._from_file('clik_node', 'helix.radius') == ''
    monkeypatch.setattr(sys, 'argv', ['clik_node', *files, '-p', 'clik.damping:=-1.0'])
    assert parameters._from_file('clik_node', 'clik.damping') == (
        ' (from the command line: -p clik.damping:=-1.0)')


# The vehicle of config/uam.yaml and tip_mass.yaml: weight (2 + 2 x 0.1) kg x 9.81 + 1.3 N
# = 22.882 N, and 4 b w^2 = 1.2e-4 w^2 N, so the rotors lift it from w = 436.67 rad/s.
LIFT = {'gravity': 9.81, 'uav.mass': 2.0, 'arm.link_mass': 0.1, 'scenario.tip_weight': 1.3,
        'uav.thrust_coefficient': 3.0e-5}
LIFT_KEYS = ('gravity', 'uav.mass', 'arm.link_mass', 'scenario.tip_weight',
             'uav.thrust_coefficient', 'uav.rotor_speed_max')


def _refusal(values, raw=None) -> str:
    with pytest.raises(params.ParamError) as err:
        params.check_consistency(values, raw)
    return str(err.value)


def test_lift_check_weighs_the_uav_both_links_and_the_payload_against_four_rotors():
    """The refusal of a vehicle the rotors cannot carry is at the weight, not near it.

    4 b w_max^2 against (m_uav + 2 m_link) g + tip weight: just above the threshold passes,
    just below is refused with the figures it compared; without the links and the payload
    the threshold moves to sqrt(m g / 4 b) = 404.35 rad/s.
    """
    params.check_consistency({**LIFT, 'uav.rotor_speed_max': 437.0})
    msg = _refusal({**LIFT, 'uav.rotor_speed_max': 436.0})
    assert msg == ('the rotors cannot lift the vehicle: maximum thrust 4 b w_max^2 = '
                   '4 x 3e-05 x 436^2 = 22.8115 N is not above the weight 22.882 N '
                   '(2.2 kg x 9.81 m/s^2 + tip weight 1.3 N; uav.mass, arm.link_mass, '
                   'uav.thrust_coefficient, uav.rotor_speed_max)')
    bare = {'gravity': 9.81, 'uav.mass': 2.0, 'uav.thrust_coefficient': 3.0e-5}
    params.check_consistency({**bare, 'uav.rotor_speed_max': 405.0})
    assert 'the weight 19.62 N (2 kg x 9.81 m/s^2;' in _refusal(
        {**bare, 'uav.rotor_speed_max': 404.0})
    # a set of values without the model's keys is not checked for lift
    for key in ('gravity', 'uav.mass', 'uav.thrust_coefficient', 'uav.rotor_speed_max'):
        params.check_consistency({k: v for k, v in {**LIFT, 'uav.rotor_speed_max': 436.0}.items()
                                  if k != key})


def test_lift_check_names_the_file_of_each_key_of_the_weight_and_thrust():
    """The refusal names the file that set whichever key of the comparison it read."""
    for key in LIFT_KEYS:
        values = {**LIFT, 'uav.rotor_speed_max': 436.0}
        assert _refusal(values, {key: (values[key], 'x.yaml')}).startswith(
            'x.yaml: the rotors cannot lift the vehicle'), key


def test_lowest_rotor_speed_that_lifts_the_vehicle_is_refused():
    """4 b w_min^2 at or above the weight: the vehicle could neither hover nor descend."""
    values = {**LIFT, 'uav.rotor_speed_max': 1000.0}
    params.check_consistency({**values, 'uav.rotor_speed_min': 436.0})  # 22.81 N < 22.882
    msg = _refusal({**values, 'uav.rotor_speed_min': 437.0},
                   {'uav.rotor_speed_min': (437.0, 'm.yaml')})
    assert msg == ('m.yaml: uav.rotor_speed_min: the rotors at their lowest speed push '
                   '22.9163 N, not below the weight 22.882 N: the vehicle could neither '
                   'hover nor descend')


def test_inertia_check_is_the_triangle_inequality_of_principal_moments():
    """Each principal moment at most the sum of the other two (a flat plate is the limit)."""
    params.check_consistency({'uav.inertia': [1.24, 1.24, 2.48]})  # config/uam.yaml: the limit
    params.check_consistency({'uav.inertia': [1.0, 1.0, 1.9]})
    for inertia, axis, value, others in (([3.0, 1.0, 1.0], 'x', 3, 2),
                                         ([1.0, 2.5, 1.0], 'y', 2.5, 2),
                                         ([1.0, 1.0, 2.1], 'z', 2.1, 2)):
        msg = _refusal({'uav.inertia': inertia}, {'uav.inertia': (inertia, 'i.yaml')})
        assert msg == (f'i.yaml: uav.inertia: I{axis}{axis} = {value:g} exceeds the sum of the '
                       f'other two ({others:g}): no rigid body has these principal moments')


def test_rates_refusal_names_the_file_that_set_either_rate():
    """The last file (in override order) of the two rates is named; each rate counts."""
    bad = {'rates.physics': 1000.0, 'rates.control': 300.0}
    for key in bad:
        with pytest.raises(params.ParamError, match=r'^r\.yaml: rates\.control: 300\.0 Hz'):
            params.check_rates(bad, {key: (bad[key], 'r.yaml')})
    raw = {'rates.control': (300.0, 'a.yaml'), 'rates.physics': (1000.0, 'b.yaml')}
    with pytest.raises(params.ParamError, match=r'^b\.yaml: '):
        params.check_rates(bad, raw, ['a.yaml', 'b.yaml'])
    with pytest.raises(params.ParamError, match=r'^a\.yaml: '):
        params.check_rates(bad, raw, ['b.yaml', 'a.yaml'])


def test_a_group_name_given_a_value_lists_the_group(tmp_path):
    """`helix: 5.0`: refused naming the file, the group and up to three of its keys."""
    f = tmp_path / 'g.yaml'
    files = list(params.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    for key, listed in (('rates', 'rates.control, rates.physics'),
                        ('pick_and_place', 'pick_and_place.hold_time, '
                         'pick_and_place.move_time, pick_and_place.waypoints'),
                        ('clik', 'clik.acceleration_filter, clik.damping, clik.gain, ...')):
        f.write_text(f'/**:\n  ros__parameters:\n    {key}: 5.0\n')
        with pytest.raises(params.ParamError) as err:
            params.load(files)
        assert str(err.value) == (f'{f}: {key}: a group of parameters ({listed}), '
                                  'not a value'), key


def test_a_node_setting_is_accepted_and_left_out(tmp_path):
    f = tmp_path / 'n.yaml'
    f.write_text('/**:\n  ros__parameters:\n    command_timeout: 0.5\n')
    files = list(params.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    p = params.load(files, node_setting=lambda key: key == 'command_timeout')
    assert 'command_timeout' not in p and p['gravity'] == 9.81
    with pytest.raises(params.ParamError, match='command_timeout: unknown parameter'):
        params.load(files)


def test_missing_key_names_every_file_read(tmp_path):
    files = params.config_files(CONFIG, 'nominal', 'stwca')[1:3]
    with pytest.raises(params.ParamError) as err:
        params.load(files, specs=params.MODEL_SPECS, strict_unknown=False)
    assert str(err.value).startswith(f'{files[0]}, {files[1]}: missing key gravity')
    without_law = params.config_files(CONFIG, 'nominal', 'stwca')[:2]
    with pytest.raises(params.ParamError, match=': missing key '):  # control.law among them
        params.load(without_law, strict_unknown=False)


def test_load_and_check_model_apply_a_node_section_to_that_node_only(tmp_path):
    f = tmp_path / 'f.yaml'
    f.write_text('/**:\n  ros__parameters:\n    scenario:\n      tip_weight: 0.5\n'
                 'sim_node:\n  ros__parameters:\n    scenario:\n      tip_weight: 900.0\n')
    files = list(params.config_files(CONFIG, 'tip_mass', 'stwca')) + [f]
    assert params.load(files, node_name='clik_node')['scenario.tip_weight'] == 0.5
    params.check_model(files, 'clik_node')
    with pytest.raises(params.ParamError, match=f'^{f}: the rotors cannot lift the vehicle'):
        params.check_model(files, 'sim_node')
    with pytest.raises(params.ParamError, match=f'^{f}: the rotors cannot lift the vehicle'):
        params.load(files, node_name='sim_node')


def test_load_names_the_last_file_of_the_keys_in_conflict(tmp_path):
    """The file that overrode one of the keys in conflict is named, not the model file."""
    f = tmp_path / 'o.yaml'
    files = list(params.config_files(CONFIG, 'nominal', 'stwca')) + [f]
    for text, words in (('rates:\n      physics: 1500.0', 'rates.control: 1000.0 Hz'),
                        ('uav:\n      rotor_speed_max: 100.0', 'the rotors cannot lift'),
                        ('arm:\n      link_mass: 1.0', 'arm.link_inertia_joint: ')):
        f.write_text(f'/**:\n  ros__parameters:\n    {text}\n')
        with pytest.raises(params.ParamError) as err:
            params.load(files)
        assert str(err.value).startswith(f'{f}: {words}'), str(err.value)


def test_consistency_refusals_name_the_file_of_each_key_compared():
    speeds = {'uav.rotor_speed_min': 900.0, 'uav.rotor_speed_max': 800.0}
    link = {'arm.link_inertia_joint': 0.0015, 'arm.link_mass': 0.1, 'arm.link_length': 0.25}
    for values, words in ((speeds, 'uav.rotor_speed_min: 900.0 is above'),
                          (link, 'arm.link_inertia_joint: 0.0015 must exceed')):
        for key in values:
            msg = _refusal(values, {key: (values[key], 'k.yaml')})
            assert msg.startswith(f'k.yaml: {words}'), (key, msg)
        raw = {k: (v, f'{k}.yaml') for k, v in values.items()}
        for last in values:
            order = [f'{k}.yaml' for k in values if k != last] + [f'{last}.yaml']
            with pytest.raises(params.ParamError, match=f'^{last}.yaml: '):
                params.check_consistency(values, raw, order)
    # the inertia about the joint must exceed m (L/2)^2: equal to it is refused
    m, length = 0.1, 0.25
    assert 'must exceed' in _refusal({'arm.link_inertia_joint': m * (length / 2.0) ** 2,
                                      'arm.link_mass': m, 'arm.link_length': length})


def test_a_section_name_is_its_last_name_whatever_it_ends_with():
    assert params._section('/ns/sim_nodeX') == 'sim_nodeX'
    assert params._section('quad_controllerXX/') == 'quad_controllerXX'


def test_a_shared_key_in_a_node_section_names_the_file_and_the_section(tmp_path):
    f = tmp_path / 's.yaml'
    f.write_text('/ns/sim_node:\n  ros__parameters:\n    gravity: 1.0\n')
    with pytest.raises(params.ParamError) as err:
        params.read_yaml_params(f, 'sim_node')
    assert str(err.value).startswith(f'{f}: /ns/sim_node: gravity is read by sim_node, '
                                     'clik_node'), str(err.value)


def _parse_refusal(text) -> str | None:
    try:
        param_files.parse_yaml(text, 'w.yaml')
    except params.ParamError as exc:
        return str(exc)
    return None


def _bounded(pad: int, aliases_first: bool) -> str:
    # s expands to 10 values, m to 34; 585 aliases of m and `pad` scalars: 20000 values
    # with pad = 65 (the scalars: the 4 keys, s's 9, m's 2 keys, the pad)
    head = 's: &s [1, 2, 3, 4, 5, 6, 7, 8, 9]\nm: &m {a: *s, b: [*s, *s]}\n'
    t = 't: [' + ', '.join(['*m'] * 585) + ']\n'
    p = 'pad: [' + ', '.join(['0'] * pad) + ']\n'
    return head + (t + p if aliases_first else p + t)


def test_yaml_bounds_are_exact_and_say_which_and_where():
    """MAX_NODES values (aliases expanded) and MAX_DEPTH levels pass; one more is refused."""
    assert param_files.MAX_NODES == 20000 and param_files.MAX_DEPTH == 64
    assert _parse_refusal(_bounded(65, True)) is None
    assert _parse_refusal(_bounded(65, False)) is None
    assert _parse_refusal(_bounded(66, True)) == (
        'w.yaml: refused: more than 20000 values (line 4)')
    assert _parse_refusal(_bounded(66, False)) == (
        'w.yaml: refused: an alias to line 2 takes it past 20000 values (aliases expanded)')
    deep = 'a:\n  ' + '[' * 63 + ']' * 63  # the root mapping and 63 sequences
    assert _parse_refusal(deep) is None
    assert _parse_refusal('a:\n  ' + '[' * 64 + ']' * 64) == (
        'w.yaml: refused: nested more than 64 levels deep (line 2)')
    # the depth is back to its own after a sibling
    assert _parse_refusal('a: [[], ' + '[' * 62 + ']' * 62 + ']') is None
    assert _parse_refusal('a: [[], ' + '[' * 63 + ']' * 63 + ']') == (
        'w.yaml: refused: nested more than 64 levels deep (line 1)')
    assert _parse_refusal('a: 1\nb: &b [1, *b]\n') == (
        'w.yaml: refused: line 2: an alias inside the node it refers to (a structure that '
        'contains itself)')
    assert _parse_refusal('a: \x07\n').startswith(
        'w.yaml: not valid YAML (unacceptable character #x0007')


def test_read_text_file_limits_and_errors(tmp_path):
    f = tmp_path / 'f.yaml'
    f.write_text('0123456789')
    assert param_files.read_text_file(f, limit=10) == '0123456789'
    with pytest.raises(params.ParamError) as err:
        param_files.read_text_file(f, limit=9)
    assert str(err.value) == f'{f}: 10 bytes, more than the 9 a parameter file may have'
    with pytest.raises(params.ParamError) as err:
        param_files.read_text_file(f / 'x')
    assert str(err.value) == f'{f / "x"}: cannot read (Not a directory)'
    mem = '/proc/self/mem'  # Linux: a regular file whose read at offset 0 fails
    if os.path.exists(mem):
        with pytest.raises(params.ParamError, match=r'^/proc/self/mem: cannot read \('):
            param_files.read_text_file(mem)


def test_config_files_refuse_a_path_for_a_name_and_name_the_trajectory(tmp_path):
    for kind, folder in (('scenario', 'scenarios'), ('controller', 'controllers'),
                         ('trajectory', 'trajectories')):
        for name in ('', '..', '.', 'a/b'):
            names = {'scenario': 'nominal', 'controller': 'pid', kind: name}
            with pytest.raises(params.ParamError) as err:
                params.config_files(CONFIG, names['scenario'], names['controller'],
                                    names.get('trajectory'))
            assert str(err.value) == (f'{kind} {name!r}: a file name of {CONFIG / folder} '
                                      'without .yaml, not a path'), (kind, name)
    files = params.config_files(CONFIG, 'nominal', 'pid', 'lemniscate')
    assert [f.relative_to(CONFIG).as_posix() for f in files] == [
        'uam.yaml', 'mission.yaml', 'trajectories/lemniscate.yaml', 'controllers/pid.yaml',
        'scenarios/nominal.yaml']
    with pytest.raises(params.ParamError) as err:
        params.config_files(CONFIG, 'nominal', 'pid', 'spiral')
    assert str(err.value) == (f'{CONFIG / "trajectories" / "spiral.yaml"}: no such trajectory '
                              '"spiral" (choices: helix, lemniscate, pick_and_place)')


def test_lift_refusals_at_the_weight_exactly_and_the_file_of_each_key():
    """Thrust equal to the weight is refused (at w_max: cannot climb; at w_min: cannot descend)."""
    exact = {'gravity': 4.0, 'uav.mass': 1.0, 'uav.thrust_coefficient': 0.25}  # 4 b 2^2 = 4 N
    assert _refusal({**exact, 'uav.rotor_speed_max': 2.0}).startswith(
        'the rotors cannot lift the vehicle')
    assert _refusal({**exact, 'uav.rotor_speed_min': 2.0, 'uav.rotor_speed_max': 9.0}).startswith(
        'uav.rotor_speed_min: the rotors at their lowest speed push 4 N')
    values = {**LIFT, 'uav.rotor_speed_min': 437.0, 'uav.rotor_speed_max': 1000.0}
    for key in ('uav.rotor_speed_min', *LIFT_KEYS[:-1]):
        assert _refusal(values, {key: (values[key], 'x.yaml')}).startswith(
            'x.yaml: uav.rotor_speed_min: the rotors at their lowest speed'), key
