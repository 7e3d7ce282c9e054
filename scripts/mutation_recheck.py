"""Re-test the survivors of the last mutmut run with tests written since (issue 14).

Run by ``MUTATION_RECHECK=1 scripts/mutation.sh`` in the run's work folder:

    python mutation_recheck.py [--shard K/N] [-k EXPRESSION] TEST_FILE...

A full run takes tens of minutes; a test written to kill some survivors should not need
another. This copies the TEST_FILEs (paths in the repository) into the run's
``mutants/tests``, runs them in this one process once unmutated (they must pass), then
once per survivor of ``mutmut-results.txt`` (each in a child forked from this process,
so that a mutant that crashes ends only its child) with that mutant switched on, the way
mutmut switches it (``MUTANT_UNDER_TEST``, read by mutmut's trampolines at every call): only
the tests that call the mutated function (found as mutmut finds them; ``-k`` leaves out
tests by name as the run's selection does, and scripts/mutation_order.py's rules those
that the run left out for that mutant), the fastest first, and writes
``mutants/rechecked.json``: {mutant: 'killed' | 'survived'} (with ``--shard K/N``, the
K-th of N interleaved parts of the survivors, into ``rechecked-K.json``: N processes side
by side), which scripts/mutation_report.py counts, as it goes. Prints a line per killed
mutant and the totals.

Exit status 0; 2 with one line if the run folder is missing or the tests cannot run (a test
that fails unmutated is left out, named).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import signal
import sys
from pathlib import Path

UNDETECTED = ('survived', 'no tests', 'suspicious')


class _TimedOut(Exception):
    """A mutant ran longer than TIMEOUT."""


TIMEOUT = 120  # s for one mutant's run of the tests (a mutant may loop for ever)


def _alarm(signum, frame):
    raise _TimedOut()


def _pytest(tests: list[str]) -> int:
    """Return pytest's exit code for ``tests`` in a child process (its output swallowed).

    The child is forked from this process, so the imports and compiled kernels are
    there already; a mutant that corrupts memory (an index past a compiled kernel's array:
    `Plant.x` one size too long once aborted the whole re-check) or loops for ever ends the
    child only, and counts as killed, as mutmut counts a crash or a time-out.

    :param tests: the test node ids to run.
    :return: pytest's exit code (0: all passed, the mutant survived); 3 on a time-out;
        128 + the signal for a child that crashed.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the child: run the tests, never return into the caller's loop
        code = 1
        try:
            import pytest
            signal.signal(signal.SIGALRM, _alarm)
            signal.alarm(TIMEOUT)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                code = int(pytest.main(['-x', '-q', '-p', 'no:cacheprovider', *tests]))
        except _TimedOut:
            code = 3
        except BaseException:  # (anything: the parent reads only the exit status)
            code = 1
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        return 128 + os.WTERMSIG(status)
    return os.WEXITSTATUS(status)


class _Hits:
    """A pytest plugin: which mutated functions each test calls (mutmut's "stats" mode).

    mutmut's trampolines report every call of a mutated function while the mutant under
    test is ``stats``; the report goes to the hook replaced here, as mutmut's own stats
    collection records it.
    """

    def __init__(self):
        self.now: set[str] = set()
        self.by_test: dict[str, set[str]] = {}
        self.failed: set[str] = set()

    def hit(self, name: str, caller: str | None = None) -> None:
        self.now.add(name)

    def pytest_runtest_call(self, item):
        self.now = set()

    def pytest_runtest_teardown(self, item):
        self.by_test[item.nodeid] = self.now

    def pytest_runtest_logreport(self, report):
        if report.failed:
            self.failed.add(report.nodeid)


def _tests_by_function(tests: list[str], select: list[str]) -> dict[str, list[str]] | None:
    """Return {mutated function: [test node ids calling it]} of the tests that pass.

    A test that fails without a mutant (one written for code newer than the run's) can
    kill nothing: it is left out, and named on stderr.

    :param tests: the test files.
    :param select: pytest's ``-k EXPRESSION`` arguments, or [].
    :return: the passing tests of each mutated function they call; None if pytest could
        not run them (collection or usage error) or none passed.
    """
    import pytest
    from mutmut.mutation import trampoline
    hits = _Hits()
    trampoline.record_trampoline_hit = hits.hit
    os.environ['MUTANT_UNDER_TEST'] = 'stats'
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = pytest.main(['-q', '-p', 'no:cacheprovider', *select, *tests], plugins=[hits])
    os.environ['MUTANT_UNDER_TEST'] = ''
    if rc not in (0, 1) or not set(hits.by_test) - hits.failed:
        return None
    for test in sorted(hits.failed):
        print(f'mutation_recheck: {test} fails without a mutant: left out', file=sys.stderr)
    out: dict[str, list[str]] = {}
    for test, funcs in hits.by_test.items():
        for f in funcs if test not in hits.failed else ():
            out.setdefault(f, []).append(test)
    return out


def main(argv: list[str]) -> int:
    """Re-test the survivors with the test files ``argv`` (repository paths).

    :param argv: ``[--shard K/N] [-k EXPRESSION] TEST_FILE...``.
    :return: the exit status (0; 2 if there is no run or the tests fail unmutated).
    """
    shard, shards = 0, 1
    if argv[:1] == ['--shard']:  # K/N: the K-th of N interleaved parts of the survivors
        shard, shards = (int(x) for x in argv[1].split('/'))
        argv = argv[2:]
    select = argv[:2] if argv[:1] == ['-k'] else []
    argv = argv[len(select):]
    run = Path.cwd()
    results = run / 'mutmut-results.txt'
    if not results.exists() or not (run / 'mutants').is_dir():
        print(f'mutation_recheck: no finished run in {run} (run scripts/mutation.sh first)',
              file=sys.stderr)
        return 2
    survivors = [ln.split(':')[0].strip() for ln in results.read_text().splitlines()
                 if ln.strip() and ln.rsplit(':', 1)[-1].strip() in UNDETECTED]
    tests = []
    for f in argv:
        shutil.copy(f, run / 'mutants' / 'tests' / Path(f).name)
        tests.append(str(Path('tests') / Path(f).name))
    os.chdir(run / 'mutants')
    sys.path[:0] = ['src', 'tests']
    by_function = _tests_by_function(tests, select)
    if by_function is None:
        print(f'mutation_recheck: {" ".join(tests)}: pytest could not run them, or none passed '
              'without a mutant', file=sys.stderr)
        return 2
    # the run's rules (scripts/mutation_order.py): which tests a mutant's run leaves out,
    # and its tests fastest first by the run's own durations
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import mutation_order
    durations = mutation_order._load(Path.cwd())
    verdict = {}
    out = Path('rechecked.json' if shards == 1 else f'rechecked-{shard}.json')
    for name in survivors[shard::shards]:
        calling = sorted((t for t in by_function.get(re.sub(r'__mutmut_\d+$', '', name), [])
                          if not (mutation_order.cannot_kill(t, name)
                                  or mutation_order.outside_own_tests(t, name))),
                         key=lambda t: durations.get(t, float('inf')))
        os.environ['MUTANT_UNDER_TEST'] = name
        verdict[name] = 'killed' if calling and _pytest(calling) != 0 else 'survived'
        if verdict[name] == 'killed':
            print('   killed', name)
        out.write_text(json.dumps(verdict, indent=1))  # as it goes: a stopped re-check counts
    os.environ['MUTANT_UNDER_TEST'] = ''
    out.write_text(json.dumps(verdict, indent=1))
    killed = sum(v == 'killed' for v in verdict.values())
    print(f'mutation_recheck: {killed} of {len(verdict)} survivors killed by {" ".join(argv)}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
