# The whole environment in one file: `source ros2_ws/env.sh` (bash or zsh, from any directory).
#
# After it, every documented command works in this shell: the venv's python (rclpy, the message
# packages, torch), the fish_* packages of the colcon install (ros2_ws/install, built by `make build`)
# on AMENT_PREFIX_PATH and PYTHONPATH, the venv's ROS message packages on AMENT_PREFIX_PATH too (so
# `ros2 interface show nav_msgs/msg/Odometry` and ament_index find them), the executables at
# ros2_ws/install/<pkg>/lib/<pkg>/<exe>, ROS_DISTRO=jazzy, ROS_VERSION=2 and ROS_PYTHON_VERSION=3 as a
# sourced distribution has them, and DDS discovery on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and
# the project's Fast DDS profile), each unless you set it before.
if [ -n "${BASH_SOURCE[0]:-}" ]; then _fish_ws=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
else _fish_ws=$(cd "$(dirname "$0")" && pwd); fi
_fish_root=$(dirname "$_fish_ws")
if [ ! -f "$_fish_ws/install/setup.bash" ] || [ ! -x "$_fish_root/.venv/bin/python" ]; then
  echo "ros2_ws/env.sh: run 'make build' in $_fish_root first" >&2
else
  # shellcheck disable=SC1091
  . "$_fish_root/.venv/bin/activate"
  case ":${AMENT_PREFIX_PATH:-}:" in *":$_fish_root/.venv:"*) ;;
    *) export AMENT_PREFIX_PATH="$_fish_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$_fish_ws/install" . "$_fish_ws/install/setup.sh"
  # what a sourced ROS 2 distribution sets (ros2 doctor, launch files and tools read them)
  export ROS_DISTRO="${ROS_DISTRO:-jazzy}" ROS_VERSION="${ROS_VERSION:-2}" ROS_PYTHON_VERSION="${ROS_PYTHON_VERSION:-3}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" = LOCALHOST ]; then
    export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_fish_ws/install/fish_bringup/share/fish_bringup/params/fastdds_localhost.xml}"
  fi
fi
unset _fish_ws _fish_root
