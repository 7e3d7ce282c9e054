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
rc=0
"$root/.venv/bin/python" -m pytest tests "$@" || rc=$?
# pytest exits 5 when it collected nothing: a suite that ran no test must not pass.
[ "$rc" -ne 5 ] || echo "test.sh: pytest collected no tests" >&2
exit "$rc"
