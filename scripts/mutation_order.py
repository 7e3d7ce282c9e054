"""A pytest plugin of scripts/mutation.sh: each mutant's tests run fastest first.

mutmut runs the tests that call a mutated function with ``-x``: the first failing test
ends the mutant's run. A mutant that the first test kills costs that test only, so the
order decides most of the run's time (nine mutants in ten are killed). mutmut hands its
test ids over as a set, in no useful order; this plugin sorts them by the duration mutmut
measured for each in its stats run (``mutmut-stats.json`` in the rootdir, the run's
``mutants/``), fastest first. Which tests run, and so which mutants are killed, does not
change: only how soon a mutant is found out. Tests without a recorded duration keep their
place after the timed ones. Before the stats run has written its file, nothing is sorted.

It also leaves out, for a mutant, a test that compares two runs of the same code except
some modules, when the mutant is in none of them (:data:`COMPARES_ONLY`): the mutant
changes both runs alike, so the comparison cannot fail on it. Such a comparison is the
slowest test of the selection (nine pairs of 3 s runs, about 40 s), and a surviving mutant
runs every test that calls its function: in a run of 2026-12-17 that test was 85% of the
time spent on survivors (3780 of 4461 s), which were 69% of the run's.

Loaded by mutmut's pytest arguments (``-p mutation_order``); mutation.sh copies this file
into the run's folder (mutmut's ``also_copy``), which mutmut puts on ``sys.path``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

# {test (node id up to its parameters): the mutants it can kill, as prefixes of mutmut's
# names}. tests/test_kernels.py's whole-run comparison flies each case twice: once with
# the compiled controllers and mixer, once with the Python classes (QuadController and
# ComputedTorque built anew, without the run's shared model, and a new Mixer); everything
# else (the plant's dynamics and RK4, CLIK and its kernel, the trajectory, the disturbance,
# the schedule's ticks, the codecs of the state, the metrics) is the same code in both.
# So it can fail only on a mutant of what differs or builds what differs: the controllers
# and their kernels, the mixer, the model and the typed parameters they are built from
# (uam_core.physical), and Simulation.__init__ and Plant.__init__, which build the run's
# own. Not the loading and checking of the parameters (uam_core.params, param_files,
# spec_groups): the test loads them once and hands the same dict to both runs, and the
# blocks take only constants and ParamError from those modules. (Listed until 2026-12-24,
# their surviving mutants each flew the nine pairs: the run's last 700 mutants, all of
# loading, went at 4 a minute.)
COMPARES_ONLY = {
    'tests/test_kernels.py::test_whole_runs_compiled_agree_with_the_python_classes': (
        'uam_core.control.', 'uam_core.kernels.x', 'uam_core.kernels.loops_fast.',
        'uam_core.kernels.mixer_fast.', 'uam_core.plant.xǁMixerǁ',
        'uam_core.plant.x__fit__mutmut_', 'uam_core.plant.xǁPlantǁ__init____mutmut_',
        'uam_core.schedule.xǁSimulationǁ__init____mutmut_',
        'uam_core.model.', 'uam_core.physical.'),
}


def cannot_kill(nodeid: str, mutant: str) -> bool:
    """Return whether test ``nodeid`` compares runs that ``mutant`` changes alike.

    :param nodeid: a test's node id (parameters included).
    :param mutant: mutmut's name of the mutant under test (``module.function__mutmut_N``).
    :return: True if the test is in :data:`COMPARES_ONLY` and the mutant in none of the
        modules it compares; False for any other test, or a name that is no mutant's
        (mutmut's stats and forced-fail runs).
    """
    if '__mutmut_' not in mutant:
        return False
    kills = COMPARES_ONLY.get(nodeid.split('[', 1)[0])
    return kills is not None and not mutant.startswith(kills)


# {mutants (prefixes of mutmut's names): the test files their runs keep}. The loading and
# checking of the parameters is called by nearly every test (each loads the config), so a
# surviving mutant of it ran the whole fast selection, about 4 min of CPU: the run's last
# 700 mutants went at 4 a minute. What checks that code is its own tests (the schema, the
# files, the cross-key checks, the typed parameters, the waypoints); the other tests only
# load the shipped config through it. A mutant these files miss counts as a survivor, so
# the rule can lower the score, never raise it.
OWN_TESTS = {
    ('uam_core.params.', 'uam_core.param_files.', 'uam_core.spec_groups.'): (
        'tests/test_params.py', 'tests/test_param_readers.py', 'tests/test_typed_params.py',
        'tests/test_trajectories.py'),
}


def outside_own_tests(nodeid: str, mutant: str) -> bool:
    """Return whether ``mutant``'s run leaves test ``nodeid`` out (:data:`OWN_TESTS`).

    :param nodeid: a test's node id.
    :param mutant: mutmut's name of the mutant under test.
    :return: True if the mutant is of a module in OWN_TESTS and the test in none of its
        files; False otherwise (and for a name that is no mutant's).
    """
    if '__mutmut_' not in mutant:
        return False
    for mutants, files in OWN_TESTS.items():
        if mutant.startswith(mutants):
            return nodeid.split('::', 1)[0] not in files
    return False


_durations: dict[str, float] | None = None


def _load(rootdir: Path) -> dict[str, float]:
    """Return {test node id: seconds} of mutmut's stats run, read once per process.

    :param rootdir: pytest's rootdir (the run's ``mutants/``).
    :return: the durations; {} if the stats run has not written them (yet).
    """
    global _durations
    if _durations is None:
        try:
            data = json.loads((rootdir / 'mutmut-stats.json').read_text())
            found = {str(k): float(v) for k, v in data.get('duration_by_test', {}).items()}
        except (OSError, ValueError, AttributeError):
            return {}  # no stats yet (mutmut's stats run itself): try again next time
        _durations = found
    return _durations


def pytest_collection_modifyitems(session, config, items) -> None:
    """Leave out the tests a mutant's run does not need, and sort the rest fastest first.

    Left out: those that cannot kill it (:func:`cannot_kill`) and those not its module's
    own (:func:`outside_own_tests`).

    Sorted in place by recorded duration (stable for ties).

    :param session: the pytest session (unused).
    :param config: the pytest config (its rootpath holds mutmut-stats.json).
    :param items: the collected test items.
    """
    mutant = os.environ.get('MUTANT_UNDER_TEST', '')  # set by mutmut in each mutant's fork
    dropped = [item for item in items if cannot_kill(item.nodeid, mutant)
               or outside_own_tests(item.nodeid, mutant)]
    if dropped:
        items[:] = [item for item in items if item not in dropped]
        config.hook.pytest_deselected(items=dropped)
    durations = _load(Path(config.rootpath))
    if not durations:
        return
    items.sort(key=lambda item: durations.get(item.nodeid, float('inf')))
