#!/usr/bin/env bash
# README command: the whole test suite, from the repo root. Extra arguments go to pytest.
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/setup.sh"
# Test-only system tools: Debian's chromium renders the report page headless
# (tests/test_report_page.py). Installed here, once, where apt-get can (as root).
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "test.sh: installing Debian's chromium for tests/test_report_page.py" >&2
  DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
. "$root/scripts/env.sh"
cd "$root"
# Two pytest-xdist workers, one a core. --dist loadgroup: tests/conftest.py puts the tests
# that run against the wall clock into one group (one worker runs them one after another)
# and the tests of each module-scoped fixture into one group per file (the fixture's runs
# are made once); each worker holds a ROS_DOMAIN_ID of its own. UAM_TEST_WORKERS=0: one
# process, as before.
workers=${UAM_TEST_WORKERS:-2}
xdist=()
[ "$workers" = 0 ] || xdist=(-n "$workers" --dist loadgroup)
# The twenty hand mutations (tests/test_hand_mutations.py: a pytest process per bug, minutes)
# run in scripts/mutation.sh, whose report says whether each was caught; here each is
# checked to still apply to the code and to name tests that exist.
rc=0
"$root/.venv/bin/python" -m pytest tests "${xdist[@]}" \
  --deselect tests/test_hand_mutations.py::test_every_hand_mutation_is_caught "$@" || rc=$?
# pytest exits 5 when it collected nothing: a suite that ran no test must not pass.
[ "$rc" -ne 5 ] || echo "test.sh: pytest collected no tests" >&2
exit "$rc"
