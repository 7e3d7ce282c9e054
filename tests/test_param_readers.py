"""Which node reads which parameter, and the checks of the model and the files.

The rules of node sections (``params.node_uses``), the model's cross-key check
(``params.check_model``) and the names of parameter paths that are no file
(``param_files``). A file of its own because scripts/mutation_order.py runs the
parameter modules' mutants against their own test files only (OWN_TESTS): these tests
kill them there.
"""

from __future__ import annotations

import pytest


def test_check_model_refuses_a_model_that_cannot_fly_and_leaves_the_rest_to_the_nodes(tmp_path):
    from uam_core import params
    from conftest import CONFIG

    base = list(params.config_files(CONFIG, 'nominal', 'stwca'))
    f = tmp_path / 'slow.yaml'
    # an unknown key is the node's to refuse; the model's check still runs
    f.write_text('/**:\n  ros__parameters:\n    uav:\n      rotor_speed_min: 2000.0\n'
                 '    no_such_key: 1.0\n')
    for node in ('sim_node', None):
        with pytest.raises(params.ParamError) as err:
            params.check_model([*base, f], node)
        assert str(err.value) == (f'{f}: uav.rotor_speed_min: 2000.0 is above '
                                  'uav.rotor_speed_max 1000.0')
    params.check_model(base, 'sim_node')
    bad = tmp_path / 'bad.yaml'  # a value its own check refuses: left to the node
    bad.write_text('/**:\n  ros__parameters:\n    uav:\n      rotor_speed_min: -1.0\n')
    params.check_model([*base, f, bad], 'sim_node')


def test_a_parameter_path_that_is_no_file_is_named_by_its_kind():
    import stat
    from uam_core import param_files

    for mode, kind in ((stat.S_IFDIR, 'a folder'), (stat.S_IFIFO, 'a FIFO'),
                       (stat.S_IFCHR, 'a character device'), (stat.S_IFBLK, 'a block device'),
                       (stat.S_IFSOCK, 'a socket'), (stat.S_IFLNK, 'not a file')):
        assert param_files._file_kind(mode | 0o644) == kind


@pytest.mark.parametrize('key,readers', [
    ('gravity', 'sim clik quad arm'), ('uav.mass', 'sim clik quad arm'),
    ('arm.link_mass', 'sim clik quad arm'), ('rates.physics', 'sim clik quad arm'),
    ('initial.x', 'sim'), ('scenario.uav_force_start', 'sim'),
    ('helix.radius', 'clik'), ('clik.damping', 'clik'),
    ('control.law', 'quad arm'), ('control.thrust_filter', 'quad'),
    ('control.stwca.gain_floor', 'quad arm'), ('control.pid.feedforward', 'quad'),
    ('control.stwca.roll.lambda', 'quad'), ('control.pid.z.kp', 'quad'),
    ('control.stwca.q1.lambda', 'arm'), ('control.pid.q2.kp', 'arm'),
    ('control.outer.x.kp', 'quad')])
def test_which_node_reads_a_key(key, readers):
    """Which node reads a key.

    The node sections' rule (params.node_uses): the model and rates for every node, the
    scenario for the sim, the trajectory for CLIK, the loops' gains for the controller of
    those loops, the shared STWCA options and the law for both controllers.
    """
    from uam_core import params

    short = {'sim': 'sim_node', 'clik': 'clik_node', 'quad': 'quad_controller',
             'arm': 'arm_controller'}
    for name, node in short.items():
        assert params.node_uses(node, key) == (name in readers.split()), (node, key)
    model_key = key.startswith(('gravity', 'uav.', 'arm.', 'rates.'))
    assert params.node_uses('recorder', key) == model_key


def test_a_shared_key_in_a_node_section_names_every_node_that_reads_it(tmp_path):
    from uam_core import params

    f = tmp_path / 'f.yaml'
    f.write_text('sim_node:\n  ros__parameters:\n    gravity: 1.0\n')
    with pytest.raises(params.ParamError) as err:
        params.read_yaml_params(f, 'sim_node')
    assert str(err.value) == (
        f'{f}: sim_node: gravity is read by sim_node, clik_node, quad_controller, '
        'arm_controller: set it under /** (a value for sim_node alone would make the '
        "graph's nodes disagree, and batch mode could not follow)")


def test_check_model_names_the_file_that_made_the_conflict(tmp_path):
    """Check model names the file that made the conflict.

    Two override files, one raising the lowest rotor speed, one lowering the highest:
    together they conflict, and the error names the later of the two in override order,
    the one that made the conflict (not the file of the first key).
    """
    from uam_core import params
    from conftest import CONFIG

    base = list(params.config_files(CONFIG, 'nominal', 'stwca'))
    low, high = tmp_path / 'low.yaml', tmp_path / 'high.yaml'
    low.write_text('/**:\n  ros__parameters:\n    uav:\n      rotor_speed_min: 500.0\n')
    high.write_text('/**:\n  ros__parameters:\n    uav:\n      rotor_speed_max: 400.0\n')
    for files, last in (((low, high), high), ((high, low), low)):
        with pytest.raises(params.ParamError) as err:
            params.check_model([*base, *files], 'sim_node')
        assert str(err.value) == (f'{last}: uav.rotor_speed_min: 500.0 is above '
                                  'uav.rotor_speed_max 400.0')


def test_the_clik_node_alone_reads_the_trajectory_choice():
    """The clik node alone reads the trajectory choice.

    ``trajectory`` (which path to fly) is the CLIK's, as its groups are: no other node
    declares it.
    """
    from uam_core import params

    assert params.node_uses('clik_node', 'trajectory')
    assert params.node_uses('clik_node', 'lemniscate.period')
    for node in ('sim_node', 'quad_controller', 'arm_controller'):
        assert not params.node_uses(node, 'trajectory'), node
