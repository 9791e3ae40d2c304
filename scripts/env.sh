# Source me: activates the project's .venv and the colcon install space (no ROS underlay needed).
# On a machine with ROS installed, source /opt/ros/jazzy/setup.bash first instead of the venv.
_doggo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export DOGGO_ROOT="$_doggo_root"
if [ -z "${ROS_DISTRO:-}" ] || [ -d "$_doggo_root/.venv" ]; then
  # shellcheck disable=SC1091
  . "$_doggo_root/.venv/bin/activate"
  export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"
fi
if [ -f "$_doggo_root/ros2_ws/install/setup.bash" ]; then
  # install/setup.bash breaks under `set -u` (docs/build.md): relax it while sourcing.
  _doggo_u=$(set +o | grep nounset); set +u
  # shellcheck disable=SC1091
  . "$_doggo_root/ros2_ws/install/setup.bash"
  eval "$_doggo_u"
fi
export PYTHONDONTWRITEBYTECODE=1
unset _doggo_root _doggo_u
