#!/usr/bin/env bash
# README command: the whole test suite, from the repo root. Extra arguments go to pytest.
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/setup.sh"
. "$root/scripts/env.sh"
cd "$root"
rc=0
"$root/.venv/bin/python" -m pytest tests "$@" || rc=$?
# pytest exits 5 when it collected nothing: a suite that ran no test must not pass.
[ "$rc" -ne 5 ] || echo "test.sh: pytest collected no tests" >&2
exit "$rc"
