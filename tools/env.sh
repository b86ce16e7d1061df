# Source this file (bash) to work with the project from a pip install:
#   source tools/env.sh
# It activates .venv, puts the venv's ROS 2 packages and the built workspace on the ament and
# CMake paths, and keeps DDS discovery on this machine unless the caller chose otherwise.
_rlsct_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# The venv and colcon scripts read unset variables; allow that while they run (set -u callers).
_rlsct_opts=$-
set +u
# shellcheck disable=SC1091
source "$_rlsct_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_rlsct_root/ros2_ws/install/setup.bash" ]; then
  # colcon's setup script prepends the workspace packages to AMENT_PREFIX_PATH and PYTHONPATH.
  # shellcheck disable=SC1091
  source "$_rlsct_root/ros2_ws/install/setup.bash"
fi
# Localhost discovery by default: never multicast onto the network unless asked to.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
case $_rlsct_opts in *u*) set -u ;; esac
unset _rlsct_root _rlsct_opts
