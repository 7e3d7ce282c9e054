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
``mutants/rechecked.json``: {mutant: 'killed' | 'timed out' | 'survived'} (with
``--shard K/N``, the K-th of N interleaved parts of the survivors, into
``rechecked-K.json``: N processes side by side), which scripts/mutation_report.py
counts, as it goes. Prints a line per mutant killed or timed out, and the totals.

Exit status 0; 2 with one line if the run folder is missing, the tests cannot run (a test
that fails unmutated is left out, named) or a mutant's tests end in a way that says nothing
of it (pytest interrupted or unable to run them, a child killed from outside); 130 on
SIGINT or SIGTERM (the verdicts so far are kept).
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
import time
from pathlib import Path

UNDETECTED = ('survived', 'no tests', 'suspicious')


class _Stopped(Exception):
    """SIGINT or SIGTERM reached the re-check: its child is stopped, its results kept."""


TIMEOUT = 120  # s of CPU time for one mutant's run of the tests (a mutant may loop for ever)
WALL_TIMEOUT = 4 * TIMEOUT  # s of wall time, for a child that waits instead of computing
# How a child ends that says its mutant was detected: pytest's "tests failed" (1), or a
# crash of the interpreter (a mutant that writes past a compiled kernel's array).
KILLED_BY = {'exit': (1,), 'signal': (signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS,
                                      signal.SIGFPE, signal.SIGILL)}


class RecheckError(RuntimeError):
    """A child ended in a way that says nothing of its mutant (pytest could not run, OOM)."""


def _child(tests: list[str]) -> None:
    """Run ``tests`` in this forked child and end it with pytest's exit code."""
    code = 4
    try:
        import resource

        import pytest
        # the default actions: SIGXCPU ends the child even inside a compiled call
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGXCPU, signal.SIGALRM):
            signal.signal(sig, signal.SIG_DFL)
        resource.setrlimit(resource.RLIMIT_CPU, (TIMEOUT, TIMEOUT + 5))
        devnull = os.open(os.devnull, os.O_WRONLY)  # (the compiled code's output too)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        code = int(pytest.main(['-x', '-q', '-p', 'no:cacheprovider', *tests]))
    finally:
        os._exit(code)


def _pytest(tests: list[str]) -> str:
    """Run ``tests`` in a child process; return 'killed', 'timed out' or 'survived'.

    The child is forked from this process, so the imports and compiled kernels are there
    already; a mutant that corrupts memory (`Plant.x` one size too long once aborted a
    whole shard of the re-check through a compiled kernel) or loops for ever ends the
    child only. Killed: some test failed, or the interpreter crashed. Timed out (counted
    as detected, as mutmut counts it): more than TIMEOUT s of CPU time, or WALL_TIMEOUT
    s of wall time.

    :param tests: the test node ids to run.
    :return: the verdict.
    :raises RecheckError: the child ended otherwise (pytest interrupted or unable to run
        the tests, a child killed from outside): a verdict would be a guess.
    :raises _Stopped: on SIGINT or SIGTERM (the child is stopped first).
    """
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        _child(tests)
    deadline = time.monotonic() + WALL_TIMEOUT
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                return 'timed out'
            time.sleep(0.002)
    except BaseException:  # (Ctrl-C, SIGTERM: the child goes too)
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        if sig == signal.SIGXCPU:
            return 'timed out'
        if sig in KILLED_BY['signal']:
            return 'killed'
        raise RecheckError(f'the tests ended by signal {signal.Signals(sig).name}')
    code = os.WEXITSTATUS(status)
    if code == 0:
        return 'survived'
    if code in KILLED_BY['exit']:
        return 'killed'
    raise RecheckError(f'pytest exited {code} (not a test failure: interrupted, a usage '
                       'error or no tests)')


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
        try:
            shard, shards = (int(x) for x in argv[1].split('/'))
            if not 0 <= shard < shards:
                raise ValueError
        except (IndexError, ValueError):
            print(f'mutation_recheck: --shard {" ".join(argv[1:2])}: not K/N with 0 <= K < N',
                  file=sys.stderr)
            return 2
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

    def on_signal(signum, frame):
        raise _Stopped()
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        for name in survivors[shard::shards]:
            calling = sorted((t for t in by_function.get(re.sub(r'__mutmut_\d+$', '', name),
                                                         [])
                              if not (mutation_order.cannot_kill(t, name)
                                      or mutation_order.outside_own_tests(t, name))),
                             key=lambda t: durations.get(t, float('inf')))
            os.environ['MUTANT_UNDER_TEST'] = name
            verdict[name] = _pytest(calling) if calling else 'survived'
            if verdict[name] != 'survived':
                print(f'   {verdict[name]}', name)
            # as it goes (a stopped re-check counts), whole or not at all: a signal may
            # come in the middle of the write
            part = out.with_suffix('.part')
            part.write_text(json.dumps(verdict, indent=1))
            os.replace(part, out)
    except RecheckError as exc:
        print(f'mutation_recheck: {name}: {exc}; stopped (the verdicts so far are in {out})',
              file=sys.stderr)
        return 2
    except _Stopped:
        print(f'mutation_recheck: stopped by a signal (the verdicts so far are in {out})',
              file=sys.stderr)
        return 130
    os.environ['MUTANT_UNDER_TEST'] = ''
    killed = sum(v != 'survived' for v in verdict.values())
    print(f'mutation_recheck: {killed} of {len(verdict)} survivors killed by {" ".join(argv)}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
