#!/usr/bin/env bash
# README command: reproduce the paper's figures and RMSE table (`uam paper`), from the repo root.
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$root/scripts/setup.sh"
. "$root/scripts/env.sh"
# Each of the six runs takes a fresh, locked domain id (uam_tools.graph.allocate_domain_id)
# rather than this shell's.
unset ROS_DOMAIN_ID
cd "$root"
exec "$root/.venv/bin/uam" paper "$@"
