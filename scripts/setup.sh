#!/usr/bin/env bash
# Set up the project on a fresh clone, idempotently: .venv, the pinned requirements, uam_core,
# uam_runtime and uam_tools editable in the venv (.venv/bin/uam), tf2_msgs built into the venv
# (scripts/build_tf2_msgs.py), and the colcon workspace ros_ws.
# Each step runs only when its inputs changed since its last success (sha256 stamps), so a
# second run takes well under a second. Tool output goes to a log shown only on failure.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
venv=$root/.venv

# Parallel runs (CI, a developer's shell) must not pip/colcon into the same tree at once.
if command -v flock >/dev/null; then exec 9>"$root/.setup-stamp.lock"; flock 9; fi

# run LOG STEP CMD...: run CMD with its output in LOG; on failure show the log's tail and stop.
run() {
  local log=$1 step=$2; shift 2
  mkdir -p "$(dirname "$log")"
  if ! "$@" >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "setup.sh: step '$step' failed (full log: $log)" >&2
    exit 1
  fi
}
sha() { sha256sum | cut -d' ' -f1; }
# stale STAMPFILE HASH: true when STAMPFILE does not hold HASH (the step must run)
stale() { [ "$(cat "$1" 2>/dev/null)" != "$2" ]; }

# 1. venv with CPython 3.11 (the ROS Jazzy wheels are built for it)
if [ ! -x "$venv/bin/python" ]; then
  py=$(command -v python3.11 || true)
  if [ -z "$py" ] && python3 -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
    py=$(command -v python3)
  fi
  [ -n "$py" ] || { echo "setup.sh: need python3.11 (or python3 being 3.11)" >&2; exit 1; }
  # Debian's own python3.11 ships venv/ensurepip separately: say so in one line.
  "$py" -c 'import ensurepip, venv' 2>/dev/null || {
    echo "setup.sh: $py has no venv/ensurepip module (on Debian: apt install python3.11-venv)" >&2
    exit 1; }
  echo "setup: creating .venv with $py"
  run "$root/ros_ws/log/setup-venv.log" venv "$py" -m venv "$venv"
else
  echo "setup: .venv present"
fi

# 2. requirements. wheel<0.46 is a build tool, not a runtime dependency: the pinned
# setuptools (<80, for colcon --symlink-install) has no bdist_wheel of its own until 70.1,
# and pip's PEP 660 editable install in step 3 needs one (wheel>=0.46 needs setuptools>=70.1).
build_tools='wheel==0.45.1'
req_hash=$( (cat requirements.txt; echo "$build_tools") | sha)
if stale "$venv/.req-stamp" "$req_hash"; then
  echo "setup: pip install -r requirements.txt (log: .venv/pip-requirements.log)"
  run "$venv/pip-requirements.log" requirements \
    "$venv/bin/python" -m pip install -r requirements.txt "$build_tools"
  echo "$req_hash" >"$venv/.req-stamp"
else
  echo "setup: requirements up to date"
fi

# 3. uam_core + uam_runtime + uam_tools editable in the venv, so that .venv/bin/uam works with nothing
# sourced. --use-pep517 forces the PEP 660 path also on the older pip that `python -m venv`
# bundles: its legacy fallback (`setup.py develop`) would honour setup.cfg's
# [develop] script_dir (meant for colcon) and put `uam` in .venv/lib/uam_tools instead of
# .venv/bin. The PEP 660 path ignores those setup.cfg options.
edit_hash=$( (echo "$req_hash"; cat src/uam_{core,runtime,tools}/setup.{py,cfg}) | sha)
if stale "$venv/.editable-stamp" "$edit_hash" || [ ! -x "$venv/bin/uam" ]; then
  echo "setup: pip install -e src/uam_core -e src/uam_runtime -e src/uam_tools (log: .venv/pip-editable.log)"
  run "$venv/pip-editable.log" editable "$venv/bin/python" -m pip install \
    --no-deps --no-build-isolation --use-pep517 -e src/uam_core -e src/uam_runtime -e src/uam_tools
  [ -x "$venv/bin/uam" ] || { echo "setup.sh: step 'editable' did not create .venv/bin/uam" >&2; exit 1; }
  echo "$edit_hash" >"$venv/.editable-stamp"
else
  echo "setup: editable packages up to date"
fi

# 4. tf2_msgs (TFMessage) for the venv: the ROS wheels lack it, and without it rclpy cannot
# publish /tf on DDS (docs/design.md section 11). scripts/build_tf2_msgs.py runs the wheels'
# rosidl generators and gcc (~5 s) and is a no-op when up to date. Exit 2 means a
# prerequisite (g++, Python.h) is missing: the project runs without /tf on DDS then.
tf2_rc=0
"$venv/bin/python" scripts/build_tf2_msgs.py >"$venv/build-tf2-msgs.out" 2>&1 || tf2_rc=$?
case $tf2_rc in
  0) echo "setup: $(tail -n 1 "$venv/build-tf2-msgs.out")" ;;
  2) echo "setup: $(tail -n 1 "$venv/build-tf2-msgs.out"); /tf stays off DDS" ;;
  *) tail -n 1 "$venv/build-tf2-msgs.out" >&2
     echo "setup.sh: step 'tf2_msgs' failed" >&2; exit 1 ;;
esac

# 5. colcon workspace. With --symlink-install, build/<pkg>/<pkg> is a symlink to the source
# package, so editing a module needs no rebuild; packaging files, the file list (new
# modules, launch files, packages) and the venv's requirements do. The stamp lives in
# install/ so that deleting install/ forces a build.
files=$(git ls-files --cached --others --exclude-standard src 2>/dev/null ||
        find src -type f ! -path '*/__pycache__/*' ! -path '*.egg-info/*' | sort)
build_hash=$( (echo "$req_hash"; echo "$files"
               cat src/*/package.xml src/*/setup.py src/*/setup.cfg) | sha)
stamp=ros_ws/install/.uam-build-stamp
if stale "$stamp" "$build_hash"; then
  echo "setup: colcon build in ros_ws (log: ros_ws/log/setup-colcon.log)"
  # drop build/install trees of packages that no longer exist under src/
  for d in ros_ws/install/*/ ros_ws/build/*/; do
    [ -d "$d" ] && [ ! -f "src/$(basename "$d")/package.xml" ] && rm -rf "$d"
  done
  # The venv's colcon, with the venv first on PATH so that every setup.py runs on the venv
  # python; a caller's sourced workspace (env.sh) must not leak into the build.
  run "$root/ros_ws/log/setup-colcon.log" colcon env -C ros_ws \
    -u AMENT_PREFIX_PATH -u COLCON_PREFIX_PATH -u PYTHONPATH PATH="$venv/bin:$PATH" \
    "$venv/bin/colcon" build --symlink-install --base-paths ../src
  echo "$build_hash" >"$stamp"
else
  echo "setup: ros_ws up to date"
fi
