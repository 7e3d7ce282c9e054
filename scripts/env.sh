# Source me from bash (". scripts/env.sh"): the environment for running nodes and tests.
# Safe to source twice; does not build anything (scripts/setup.sh does).
_uam_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# colcon's setup scripts read unset variables: tolerate a caller's `set -u` meanwhile.
case $- in *u*) _uam_u=1; set +u ;; *) _uam_u= ;; esac

# DDS discovery never leaves loopback (docs/design.md section 4). A per-shell domain id keeps
# parallel runs apart; 0, the default every stray ROS process uses, is avoided.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(($$ % 101 + 1))}
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp

# The workspace: colcon-core only generates the POSIX sh scripts (no colcon-bash installed),
# and they work from bash. They prepend install/<pkg> to AMENT_PREFIX_PATH and build/<pkg>
# plus install/<pkg>/lib/python3.11/site-packages to PYTHONPATH.
for _uam_f in "$_uam_root/ros_ws/install/setup.bash" "$_uam_root/ros_ws/install/setup.sh"; do
  if [ -f "$_uam_f" ]; then . "$_uam_f"; break; fi
done

# The venv prefix holds the ROS wheels' share/ament_index (std_msgs, rclpy, ...); without it
# ament_index_python finds only our packages once the workspace set AMENT_PREFIX_PATH.
case ":${AMENT_PREFIX_PATH:-}:" in *":$_uam_root/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH=${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$_uam_root/.venv ;; esac
case $PATH in "$_uam_root/.venv/bin:"*) ;; *) export PATH=$_uam_root/.venv/bin:$PATH ;; esac

[ -n "$_uam_u" ] && set -u
unset _uam_root _uam_f _uam_u
