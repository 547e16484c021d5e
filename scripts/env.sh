# Source this file to use TLI from a shell:  source scripts/env.sh
# Activates .venv, makes the ROS wheels' ament index visible, overlays the colcon install and keeps
# DDS discovery on this machine unless the environment says otherwise (ROS_AUTOMATIC_DISCOVERY_RANGE
# set before sourcing, e.g. SUBNET for a graph across hosts: docs/multi-host.md). Pass
# --no-workspace to skip the colcon overlay (used during setup).
_tli_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_tli_root/.venv/bin/activate"
_tli_site="$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
if [ -z "${ROS_DISTRO:-}" ]; then
  # PyPI wheels: the venv itself is the underlay prefix (it holds share/ament_index).
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export PYTHONDONTWRITEBYTECODE=1
if [ "${1:-}" != "--no-workspace" ] && [ -f "$_tli_root/ros2_ws/install/local_setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_tli_root/ros2_ws/install/local_setup.bash"
fi
unset _tli_root _tli_site
