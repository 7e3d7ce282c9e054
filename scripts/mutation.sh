#!/usr/bin/env bash
# Mutation testing of uam_core (and the node runtime's codecs) with the fast unit tests.
#
#   scripts/mutation.sh                  # every mutant; prints killed / survived / timed out
#   scripts/mutation.sh 'uam_core.plant*' # only these mutants (mutmut name globs)
#
# mutmut (requirements-dev.txt, installed here into the project's .venv) runs in a scratch
# copy laid out as mutmut expects it (src/<package>/...), outside the repository, so that
# its mutants/ folder never lands in the work tree. Only the fast unit tests run (no ROS
# graph, no subprocesses); mutmut runs for each mutant only the tests that call the
# mutated function. Both cores, at the lowest CPU priority (benchmarks may be running).
# Not part of .ci/run: it takes tens of minutes.
#
# Environment: MUTATION_WORKDIR (scratch folder, default ${TMPDIR:-/tmp}/uam-mutation,
# emptied first), MUTATION_JOBS (default 2), MUTATION_CODECS (codec files to mutate besides
# uam_core, default: cdr.py and wire.py of uam_runtime if present, else of uam_tools).
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
[ -x .venv/bin/python ] || scripts/setup.sh
.venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-dev.txt \
  2> >(grep -v "^WARNING: Location" >&2)
. scripts/env.sh
# Only the mutants may be imported: no workspace install of the original packages.
unset PYTHONPATH

work=${MUTATION_WORKDIR:-${TMPDIR:-/tmp}/uam-mutation}
jobs=${MUTATION_JOBS:-2}
case $work in /|"$root"|"$root"/*) echo "mutation.sh: MUTATION_WORKDIR must be outside the repository" >&2; exit 2 ;; esac
rm -rf "$work"
mkdir -p "$work/src"

# The packages the tests import, as src/<package> (mutmut derives module names from paths).
for pkg in uam_core uam_tools uam_runtime; do
  [ -d "src/$pkg/$pkg" ] && cp -r "src/$pkg/$pkg" "$work/src/$pkg"
done
cp -r tests config "$work/"
find "$work" -name __pycache__ -prune -exec rm -rf {} +

# The codecs: wherever they are today (they are moving from uam_tools to uam_runtime).
if [ -z "${MUTATION_CODECS+x}" ]; then
  MUTATION_CODECS=
  for f in cdr.py wire.py; do
    for pkg in uam_runtime uam_tools; do
      if [ -f "$work/src/$pkg/$f" ]; then MUTATION_CODECS="$MUTATION_CODECS src/$pkg/$f"; break; fi
    done
  done
fi

# The fast unit tests: no node processes, no CLI subprocesses, none longer than a second
# (test_reproduction's 12 s flights and the 5 s hover flights of test_plant run in
# scripts/test.sh; here each surviving mutant would pay for them).
tests=
for t in tests/test_equations_*.py tests/test_control.py tests/test_kinematics.py \
         tests/test_plant.py tests/test_params.py tests/test_cdr.py; do
  [ -f "$t" ] && tests="$tests $t"
done
case $MUTATION_CODECS in *[a-z]*) ;; *) tests=${tests/ tests\/test_cdr.py/} ;; esac

{
  echo "[mutmut]"
  echo "source_paths = src"
  echo "only_mutate ="
  echo "    src/uam_core/*"
  for f in $MUTATION_CODECS; do echo "    $f"; done
  echo "also_copy = config"
  printf 'pytest_add_cli_args =\n    -p\n    no:cacheprovider\n    -k\n    not test_hover_holds and not test_hover_recovers\n'
  echo "pytest_add_cli_args_test_selection ="
  for t in $tests; do echo "    $t"; done
} > "$work/setup.cfg"

echo "mutation.sh: mutating src/uam_core${MUTATION_CODECS:+ and$MUTATION_CODECS} in $work"
echo "mutation.sh: tests:$tests"
start=$(date +%s)
cd "$work"
rc=0
nice -n 19 "$root/.venv/bin/mutmut" run --max-children "$jobs" "$@" > mutmut-run.log 2>&1 || rc=$?
tail -n 5 mutmut-run.log | tr '\r' '\n' | tail -n 3
"$root/.venv/bin/mutmut" export-cicd-stats > /dev/null
"$root/.venv/bin/mutmut" results > mutmut-results.txt || true
wall=$(( $(date +%s) - start ))
"$root/.venv/bin/python" - "$root/tests/MUTATION_SURVIVORS.md" "$wall" <<'EOF'
import json, re, sys
from pathlib import Path
s = json.loads(Path('mutants/mutmut-cicd-stats.json').read_text())
listed = Path(sys.argv[1]).read_text() if Path(sys.argv[1]).exists() else ''
undetected = ('survived', 'no tests', 'suspicious')
survivors = [ln.split(':')[0].strip() for ln in Path('mutmut-results.txt').read_text().splitlines()
             if ln.strip() and ln.rsplit(':', 1)[-1].strip() in undetected]
def status(name):
    m = re.search(rf'`{re.escape(name)}`[^\n]*?\*\*(\w+)\*\*', listed)
    return m.group(1) if m else None
equivalent = [n for n in survivors if status(n) == 'equivalent']
unlisted = [n for n in survivors if status(n) is None]
core = [n for n in survivors if n.startswith('uam_core.')]
detected = s['killed'] + s['timeout'] + s['segfault']
tested = detected + s['survived'] + s['no_tests'] + s['suspicious']
print(f"killed {s['killed']}, survived {s['survived']}, timed out {s['timeout']}, "
      f"no tests {s['no_tests']}, suspicious {s['suspicious']}, segfault {s['segfault']} "
      f"(of {s['total']} mutants; wall {int(sys.argv[2]) // 60} min {int(sys.argv[2]) % 60} s)")
print(f"score: {detected}/{tested} = {100.0 * detected / max(tested, 1):.1f}% of all mutants detected")
print(f"not detected: {len(survivors)} ({len(core)} in uam_core); listed as equivalent in "
      f"tests/MUTATION_SURVIVORS.md: {len(equivalent)}")
non_eq = tested - len(equivalent)
print(f"score without the equivalent mutants: {detected}/{non_eq} = {100.0 * detected / max(non_eq, 1):.1f}%")
n_core = sum(len(__import__('json').loads(p.read_text())['exit_code_by_key'])
             for p in Path('mutants/src/uam_core').rglob('*.meta'))
core_eq = [n for n in equivalent if n.startswith('uam_core.')]
print(f"uam_core: {n_core - len(core)}/{n_core - len(core_eq)} = "
      f"{100.0 * (n_core - len(core)) / max(n_core - len(core_eq), 1):.1f}% of its non-equivalent mutants killed")
if unlisted:
    print(f"{len(unlisted)} not detected and not in tests/MUTATION_SURVIVORS.md "
          f"(see {Path.cwd()}/mutmut-results.txt; `cd {Path.cwd()} && mutmut show NAME`):")
    for n in unlisted:
        print('   ', n)
EOF
exit "$rc"
