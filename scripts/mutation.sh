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
# mutated function, its fastest first. Both cores, at the lowest CPU priority by default
# (MUTATION_NICE). Not part of .ci/run: it takes tens of minutes. After mutmut, the twenty
# hand mutations of tests/test_hand_mutations.py (which .ci/run only checks still apply).
#
# Environment: MUTATION_WORKDIR (scratch folder, default ${TMPDIR:-/tmp}/uam-mutation,
# emptied first: refused if it is /, $HOME, the repository, a folder in it or above it, or
# a folder of other files than a run's), MUTATION_JOBS (default 2, at least 1),
# MUTATION_CODECS (codec files to mutate besides uam_core, default: cdr.py and wire.py of
# uam_runtime if present, else of uam_tools),
# MUTATION_REV (a git revision, e.g. HEAD: mutate that commit's code and tests instead of
# the working tree's, which others may be editing), MUTATION_WRITE=1 (rewrite
# tests/MUTATION_SURVIVORS.md: this run's survivors under the reasons of the entries they
# match, new ones as open; scripts/mutation_report.py says how they are matched),
# MUTATION_RECHECK=1 (no new run: re-test the last run's survivors in MUTATION_WORKDIR
# with today's fast unit tests, tests/test_mutation_kills.py's written to kill them
# among them, and report again;
# scripts/mutation_recheck.py), MUTATION_NICE (CPU priority, default 19, the lowest: on
# a machine others load it gets little; 0 competes as their processes do), MUTATION_HAND=0
# (skip the hand mutations of tests/test_hand_mutations.py, which a full run applies after
# mutmut's).
#
# A failed step says what failed in one line (mutmut's own message, the failing tests) and
# exits non-zero; tests/MUTATION_SURVIVORS.md is rewritten only after a whole run. A bad
# MUTATION_WORKDIR, MUTATION_JOBS, MUTATION_NICE or MUTATION_REV is refused before anything
# is emptied. Ctrl-C or SIGTERM stops a re-check's shards too (exit 130).
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
[ -x .venv/bin/python ] || scripts/setup.sh
.venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-dev.txt \
  2> >(grep -v "^WARNING: Location" >&2)
. scripts/env.sh
# Only the mutants may be imported: no workspace install of the original packages. A
# UAM_DEBUG of the caller's shell would turn the one-line errors the tests expect into
# tracebacks (mutmut's clean run failed on that once; uam_core.debug).
unset PYTHONPATH UAM_DEBUG UAM_TRACEBACK
# mutmut starts pytest afresh for each mutant, so pytest's own start-up is paid thousands of
# times: no plugins from entry points (pytest-cov, xdist, rerunfailures, colcon's: none is
# needed here; their scan and registration took about a third of a mutant's time) and no
# unraisable-exception plugin (its gc.collect() at every session's end took another third).
export PYTEST_DISABLE_PLUGIN_AUTOLOAD=1
nice=${MUTATION_NICE:-19}

work=${MUTATION_WORKDIR:-${TMPDIR:-/tmp}/uam-mutation}
# The folder is emptied (rm -rf) below: resolved first (a relative path, '..' or '//' would
# otherwise slip past the checks), and never /, $HOME, the repository, a folder inside it
# or one that holds it.
work=$(realpath -m -- "$work")
case $work in
  /|"$HOME"|"$root"|"$root"/*) bad=1 ;;
  *) case $root/ in "$work"/*) bad=1 ;; *) bad= ;; esac ;;  # a folder above the repository
esac
if [ -n "$bad" ]; then
  echo "mutation.sh: MUTATION_WORKDIR $work: must be a folder of its own outside the repository $root (it is emptied first)" >&2
  exit 2
fi
# an existing folder is emptied only if it is one of ours (a run's setup.cfg), or empty
if [ -d "$work" ] && [ -n "$(ls -A "$work" 2> /dev/null)" ] \
    && ! grep -qs '^\[mutmut\]' "$work/setup.cfg"; then
  echo "mutation.sh: MUTATION_WORKDIR $work: holds files that are not a mutation run's; give a new or empty folder (it is emptied first)" >&2
  exit 2
fi
# mutmut's messages when a step before or during the mutants fails (mutmut 3.8's wording)
mutmut_failures='Failed to run clean test|failed to collect stats|Failed to collect list of tests|Unable to force test failures|Stopping early|Stopping\.\.\.|Error|Exception'
jobs=${MUTATION_JOBS:-2}
case $jobs in
  ''|*[!0-9]*|0*) echo "mutation.sh: MUTATION_JOBS $jobs: not a whole number of processes of at least 1" >&2; exit 2 ;;
esac
case $nice in
  ''|*[!0-9-]*) echo "mutation.sh: MUTATION_NICE $nice: not a whole number (-20 to 19)" >&2; exit 2 ;;
esac
if [ -n "${MUTATION_REV:-}" ] && ! git rev-parse -q --verify "${MUTATION_REV}^{commit}" > /dev/null; then
  echo "mutation.sh: MUTATION_REV $MUTATION_REV: no such commit in $root" >&2
  exit 2
fi
# The fast unit tests: no node processes, no CLI subprocesses, none longer than a second
# (test_reproduction's 12 s flights and the 5 s hover flights of test_plant run in
# scripts/test.sh; here each surviving mutant would pay for them). The files' tests that
# start processes or fly whole runs are left out by name (slow below). fast_tests DIR: the
# files of them that DIR has, in $tests.
fast_tests() {
  tests=
  for t in tests/test_equations_*.py tests/test_control.py tests/test_kinematics.py \
           tests/test_plant.py tests/test_params.py tests/test_param_readers.py tests/test_cdr.py \
           tests/test_contracts.py tests/test_error_split.py tests/test_tf.py tests/test_urdf.py \
           tests/test_disturbance.py \
           tests/test_control_switches.py tests/test_debug.py tests/test_trajectories.py \
           tests/test_implicit_stw.py tests/test_typed_params.py tests/test_payload_pickup.py \
           tests/test_kernels.py tests/test_mutation_kills.py; do
    [ -f "$1/$t" ] && tests="$tests $t"
  done
  return 0
}
slow='test_hover_holds test_hover_recovers equal_the_graph test_uam_ test_nominal_run_parts
      test_a_bag_gives figure_is_drawn test_tf_chain_equals test_visual_topics_schemas
      test_plain_batch_bags test_each_switch_changes_a_run test_a_bad_config
      test_debug_re_raises test_node_processes test_smooth_from_hover
      test_graph_equals_batch_on_a_new_trajectory test_position_below_pid
      test_input_variation_at_most test_a_shared_model_gives_the_run test_run_with_a_pickup
      test_no_module_of_src_imports test_whole_run_compiled'
select=$(printf ' and not %s' $slow)
select=${select# and }

if [ "${MUTATION_RECHECK:-}" = 1 ]; then
  cd "$work" 2>/dev/null && [ -d mutants ] || { echo "mutation.sh: no run in $work to re-check" >&2; exit 2; }
  # the results so far (also of a run that was stopped before its end)
  "$root/.venv/bin/mutmut" export-cicd-stats > /dev/null
  "$root/.venv/bin/mutmut" results > mutmut-results.txt || true
  # today's fast unit tests (those written for survivors since the run, those added to the
  # selection since) on the run's survivors
  fast_tests "$root"
  rm -f mutants/rechecked*.json
  pids=()
  # Ctrl-C or SIGTERM stops the shards too (background jobs of a script ignore SIGINT)
  stop_shards() {
    trap - INT TERM
    [ ${#pids[@]} -eq 0 ] || kill -TERM "${pids[@]}" 2> /dev/null || true
    wait
    echo "mutation.sh: re-check stopped: tests/MUTATION_SURVIVORS.md left as it is" >&2
    exit 130
  }
  trap stop_shards INT TERM
  for ((k = 0; k < jobs; k++)); do  # a part of the survivors on each core
    nice -n "$nice" "$root/.venv/bin/python" "$root/scripts/mutation_recheck.py" \
      --shard "$k/$jobs" -k "$select" $(for t in $tests; do echo "$root/$t"; done) &
    pids+=($!)
  done
  rrc=0
  for p in "${pids[@]}"; do wait "$p" || rrc=$?; done
  trap - INT TERM
  if [ "$rrc" -ne 0 ]; then
    echo "mutation.sh: the re-check failed (exit $rrc, its line above): tests/MUTATION_SURVIVORS.md left as it is" >&2
    exit 2
  fi
  # the run's wall time: from its set-up to the last mutant's result
  last=$(find mutants -name '*.meta' -printf '%T@\n' | sort -n | tail -n 1)
  wall=$(( ${last%.*} - $(stat -c %Y setup.cfg) ))
  exec "$root/.venv/bin/python" "$root/scripts/mutation_report.py" \
    "$root/tests/MUTATION_SURVIVORS.md" "$wall" ${MUTATION_WRITE:+--write}
fi
rm -rf "$work"
mkdir -p "$work/src"

# The packages the tests import, as src/<package> (mutmut derives module names from paths).
tree=.
if [ -n "${MUTATION_REV:-}" ]; then
  tree="$work/rev"
  mkdir -p "$tree"
  git archive "$MUTATION_REV" src tests config | tar -x -C "$tree"
  echo "mutation.sh: the code and tests of $(git rev-parse --short "$MUTATION_REV")"
fi
for pkg in uam_core uam_tools uam_runtime; do
  [ -d "$tree/src/$pkg/$pkg" ] && cp -r "$tree/src/$pkg/$pkg" "$work/src/$pkg"
done
cp -r "$tree/tests" "$tree/config" "$work/"
# the hand mutations (below) run in a tree of the repository's layout: the revision's, kept
hand=$root
if [ -n "${MUTATION_REV:-}" ]; then mv "$work/rev" "$work/hand"; hand="$work/hand"; fi
# each mutant's tests fastest first (its first failing test ends it; scripts/mutation_order.py)
cp "$root/scripts/mutation_order.py" "$work/"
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

fast_tests "$work"
case $MUTATION_CODECS in *[a-z]*) ;; *) tests=${tests/ tests\/test_cdr.py/} ;; esac

{
  echo "[mutmut]"
  echo "source_paths = src"
  echo "only_mutate ="
  echo "    src/uam_core/*"
  for f in $MUTATION_CODECS; do echo "    $f"; done
  printf 'also_copy =\n    config\n    mutation_order.py\n'
  printf 'pytest_add_cli_args =\n    -p\n    no:cacheprovider\n    -p\n    no:unraisableexception\n    -p\n    mutation_order\n    -k\n    %s\n' "$select"
  echo "pytest_add_cli_args_test_selection ="
  for t in $tests; do echo "    $t"; done
} > "$work/setup.cfg"

echo "mutation.sh: mutating src/uam_core${MUTATION_CODECS:+ and$MUTATION_CODECS} in $work"
echo "mutation.sh: tests:$tests"
start=$(date +%s)
cd "$work"
rc=0
nice -n "$nice" "$root/.venv/bin/mutmut" run --max-children "$jobs" "$@" > mutmut-run.log 2>&1 || rc=$?
tail -n 5 mutmut-run.log | tr '\r' '\n' | tail -n 3
if [ "$rc" -ne 0 ]; then
  # mutmut's own last words (which step failed) and the tests that failed, if any
  why=$(tr '\r' '\n' < mutmut-run.log | { grep -E "$mutmut_failures" || true; } | tail -n 1)
  [ "$rc" -le 128 ] || why="stopped by signal $((rc - 128)) before its end${why:+; $why}"
  echo "mutation.sh: mutmut failed (exit $rc): ${why:-see the log}; log: $work/mutmut-run.log" >&2
  tr '\r' '\n' < mutmut-run.log | { grep -E '^(FAILED|ERROR) ' || true; } | head -n 10 | sed 's/^/    /' >&2
  echo "mutation.sh: tests/MUTATION_SURVIVORS.md left as it is (no report of a failed run)" >&2
  exit "$rc"
fi
"$root/.venv/bin/mutmut" export-cicd-stats > /dev/null
"$root/.venv/bin/mutmut" results > mutmut-results.txt || true
wall=$(( $(date +%s) - start ))
# a run of some mutants only (name globs) is no list of all survivors: never written
[ $# -eq 0 ] || { [ -z "${MUTATION_WRITE:-}" ] || echo "mutation.sh: only some mutants run: tests/MUTATION_SURVIVORS.md not rewritten" >&2; MUTATION_WRITE=; }
rc=0
"$root/.venv/bin/python" "$root/scripts/mutation_report.py" "$root/tests/MUTATION_SURVIVORS.md" \
  "$wall" ${MUTATION_WRITE:+--write} || rc=$?

# The twenty hand-written bugs of issue 14 (tests/test_hand_mutations.py), each put into a
# copy of uam_core, where the unit tests named for it must fail; .ci/run only checks that
# each still applies to the code (they take minutes: a pytest process per mutation).
if [ $# -eq 0 ] && [ "${MUTATION_HAND:-1}" = 1 ]; then
  hstart=$(date +%s)
  hrc=0
  (cd "$hand" && nice -n "$nice" "$root/.venv/bin/python" -m pytest -q -p no:cacheprovider \
     tests/test_hand_mutations.py > "$work/hand-mutations.log" 2>&1) || hrc=$?
  if [ "$hrc" -eq 0 ]; then
    echo "hand mutations: all of tests/test_hand_mutations.py's caught ($(tail -n 1 "$work/hand-mutations.log"); $(( $(date +%s) - hstart )) s)"
  else
    echo "mutation.sh: hand mutations NOT all caught or not applying (pytest exit $hrc): $work/hand-mutations.log" >&2
    { grep -E '^(FAILED|E  )' "$work/hand-mutations.log" || true; } | head -n 20 | sed 's/^/    /' >&2
    [ "$rc" -ne 0 ] || rc=4
  fi
fi
exit "$rc"
