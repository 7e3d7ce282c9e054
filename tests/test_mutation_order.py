"""scripts/mutation_order.py: which tests a mutant's run leaves out, and that it sorts.

The mutation run (scripts/mutation.sh) leaves out a comparison test for a mutant that
changes both compared runs alike; a wrong rule would drop a test that could kill, and the
score would fall with nothing else saying why.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location('mutation_order',
                                               ROOT / 'scripts' / 'mutation_order.py')
order = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(order)

WHOLE = 'tests/test_kernels.py::test_whole_runs_compiled_agree_with_the_python_classes'


def test_the_whole_run_comparison_is_left_out_only_for_code_both_runs_share():
    case = WHOLE + '[nominal-stwca]'
    shared = ['uam_core.clik.xǁClikǁstep__mutmut_20', 'uam_core.metrics.x_rmse__mutmut_3',
              'uam_core.trajectory.xǁHelixǁstart__mutmut_1',
              'uam_core.plant.xǁMultibodyPlantǁstep__mutmut_32',
              'uam_core.kernels.clik_fast.xǁClikRateǁ__init____mutmut_2',
              'uam_core.kernels.rk4_fast.x_stage__mutmut_1',
              'uam_core.schedule.xǁSimulationǁtick__mutmut_4',
              'uam_runtime.cdr.x_encode__mutmut_1',
              # the parameters are loaded and checked once, for both runs
              'uam_core.params.x__section__mutmut_1', 'uam_core.params.x__check_lift__mutmut_3',
              'uam_core.param_files.x_config_files__mutmut_2',
              'uam_core.spec_groups.x_check_waypoints__mutmut_1']
    differ = ['uam_core.control.quad.xǁQuadControllerǁstep__mutmut_1',
              'uam_core.control.computed_torque.xǁComputedTorqueǁstep__mutmut_62',
              'uam_core.kernels.loops_fast.x_quad_step__mutmut_1',
              'uam_core.kernels.mixer_fast.x_rotor_speeds__mutmut_1',
              'uam_core.kernels.x_jit__mutmut_1',
              'uam_core.plant.xǁMixerǁrotor_speeds__mutmut_5', 'uam_core.plant.x__fit__mutmut_3',
              'uam_core.plant.xǁPlantǁ__init____mutmut_2',
              'uam_core.schedule.xǁSimulationǁ__init____mutmut_7',
              'uam_core.model.x__hand_built__mutmut_57',
              'uam_core.physical.xǁPhysicalParamsǁfrom_params__mutmut_1']
    assert all(order.cannot_kill(case, m) for m in shared)
    assert not any(order.cannot_kill(case, m) for m in differ)
    # Plant's __init__ builds the mixer the comparison replaces; its other methods do not
    assert order.cannot_kill(case, 'uam_core.plant.xǁPlantǁreset__mutmut_15')


def test_no_other_test_and_no_run_but_a_mutants_is_left_out():
    for nodeid in ('tests/test_kernels.py::test_compiled_controllers_are_the_python_classes_'
                   'tick_by_tick', 'tests/test_equations_control.py::test_eq21_clik_tracks_'
                   'the_helix_in_closed_loop', WHOLE + 'x[nominal-pid]'):
        assert not order.cannot_kill(nodeid, 'uam_core.clik.xǁClikǁstep__mutmut_20')
    # mutmut's stats and forced-fail runs, and no mutant at all
    for name in ('', 'stats', 'fail'):
        assert not order.cannot_kill(WHOLE + '[nominal-pid]', name)


def test_every_rule_names_a_test_that_exists():
    for nodeid in order.COMPARES_ONLY:
        path, name = nodeid.split('::')
        assert f'def {name}(' in (ROOT / path).read_text(), nodeid


class _Item:
    def __init__(self, nodeid):
        self.nodeid = nodeid


class _Config:
    def __init__(self, rootpath, dropped):
        self.rootpath = rootpath
        self.hook = self
        self._dropped = dropped

    def pytest_deselected(self, items):
        self._dropped.extend(items)


def test_the_plugin_drops_the_comparison_and_sorts_the_rest_fastest_first(tmp_path,
                                                                          monkeypatch):
    (tmp_path / 'mutmut-stats.json').write_text(
        '{"duration_by_test": {"tests/a.py::slow": 2.0, "tests/a.py::fast": 0.1, "%s[x]": 9.0}}'
        % WHOLE)
    monkeypatch.setattr(order, '_durations', None)
    items = [_Item('tests/a.py::slow'), _Item(WHOLE + '[x]'), _Item('tests/a.py::new'),
             _Item('tests/a.py::fast')]
    dropped = []
    monkeypatch.setenv('MUTANT_UNDER_TEST', 'uam_core.clik.xǁClikǁstep__mutmut_1')
    order.pytest_collection_modifyitems(None, _Config(tmp_path, dropped), items)
    assert [i.nodeid for i in items] == ['tests/a.py::fast', 'tests/a.py::slow',
                                         'tests/a.py::new']
    assert [i.nodeid for i in dropped] == [WHOLE + '[x]']
    # a controller's mutant keeps it (slowest, so last)
    items = [_Item(WHOLE + '[x]'), _Item('tests/a.py::fast')]
    monkeypatch.setenv('MUTANT_UNDER_TEST',
                       'uam_core.control.quad.xǁQuadControllerǁstep__mutmut_1')
    order.pytest_collection_modifyitems(None, _Config(tmp_path, dropped), items)
    assert [i.nodeid for i in items] == ['tests/a.py::fast', WHOLE + '[x]']


def test_parameter_loading_mutants_run_their_own_tests_only():
    loading = ['uam_core.params.x__check_lift__mutmut_3',
               'uam_core.param_files.x_config_files__mutmut_2',
               'uam_core.spec_groups.x_check_waypoints__mutmut_1']
    for m in loading:
        assert not order.outside_own_tests('tests/test_params.py::test_cross_key_checks', m)
        assert not order.outside_own_tests('tests/test_typed_params.py::test_x[a]', m)
        assert order.outside_own_tests('tests/test_plant.py::test_hover_holds', m)
        assert order.outside_own_tests(WHOLE + '[nominal-stwca]', m)
    # any other module's mutants keep every test; so do mutmut's own runs
    for m in ('uam_core.plant.xǁPlantǁ__init____mutmut_2', 'uam_core.physical.x_f__mutmut_1',
              'uam_core.paramsx', 'stats', ''):
        assert not order.outside_own_tests('tests/test_plant.py::test_hover_holds', m)


def test_a_recheck_child_that_crashes_or_fails_kills_the_mutant_and_spares_the_recheck(
        tmp_path, monkeypatch):
    """A mutant's tests run in a forked child: a crash there is a kill, not the re-check's end.

    (A mutant that wrote past a compiled kernel's array once corrupted the heap and aborted
    a whole shard of the re-check.) A failing test or a crash kills; a child over its CPU
    time or its wall time is timed out; any other end (pytest finding no test, a child
    killed from outside) is an error, never a kill.
    """
    import pytest

    spec = importlib.util.spec_from_file_location(
        'mutation_recheck', ROOT / 'scripts' / 'mutation_recheck.py')
    recheck = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recheck)
    case = tmp_path / 'test_case.py'
    case.write_text('import os\nimport signal\nimport time\n\n\n'
                    'def test_passes():\n    pass\n\n\n'
                    'def test_fails():\n    assert False\n\n\n'
                    'def test_aborts():\n    os.abort()\n\n\n'
                    'def test_spins():\n    while True:\n        pass\n\n\n'
                    'def test_sleeps():\n    time.sleep(60)\n\n\n'
                    'def test_killed_from_outside():\n    os.kill(os.getpid(), signal.SIGKILL)\n')
    monkeypatch.chdir(tmp_path)
    assert recheck._pytest([f'{case}::test_passes']) == 'survived'
    assert recheck._pytest([f'{case}::test_fails']) == 'killed'
    assert recheck._pytest([f'{case}::test_aborts']) == 'killed'  # SIGABRT
    monkeypatch.setattr(recheck, 'TIMEOUT', 1)  # s of CPU time
    assert recheck._pytest([f'{case}::test_spins']) == 'timed out'
    monkeypatch.setattr(recheck, 'WALL_TIMEOUT', 1.0)
    assert recheck._pytest([f'{case}::test_sleeps']) == 'timed out'
    with pytest.raises(recheck.RecheckError, match='SIGKILL'):
        recheck._pytest([f'{case}::test_killed_from_outside'])
    with pytest.raises(recheck.RecheckError, match='exited 4'):  # no such test: usage
        recheck._pytest([f'{case}::test_none'])
    assert recheck._pytest([f'{case}::test_passes']) == 'survived'  # this process goes on
