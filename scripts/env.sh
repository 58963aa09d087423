# Source me: `. scripts/env.sh` gives this shell the venv, the built workspace and safe DDS defaults.
# Run scripts/setup first (the other scripts do it for you).
_of_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [ ! -f "$_of_root/install/setup.bash" ] || [ ! -x "$_of_root/.venv/bin/python3" ]; then
  echo "omnifleet: workspace not built; run $_of_root/scripts/setup first" >&2
  return 1 2>/dev/null || exit 1
fi
_of_nounset=$(set +o | grep nounset)
set +u
# shellcheck disable=SC1091
. "$_of_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_of_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_of_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# colcon warns that the venv prefix has no local_setup files: harmless, so silenced.
# shellcheck disable=SC1091
. "$_of_root/install/setup.bash" 2>/dev/null
eval "$_of_nounset"
export OMNIFLEET_ROOT="$_of_root"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Keep discovery on this machine unless the user asks for more (real robots: SUBNET).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
unset _of_root _of_nounset
