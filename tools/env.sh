# Source this file (bash) to get the srm-stand environment in the current shell:
# the venv, the colcon install space and the ROS variables the PyPI wheels need.
# tools/bootstrap.sh must have run first (./srm does both).
_srm_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_srm_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_srm_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup warns that the venv prefix has no local_setup file: harmless.
# shellcheck disable=SC1091
source "$_srm_root/install/setup.bash" 2>/dev/null
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Stay on this host unless the user asks for the network (docs/network.md): the project's
# Fast DDS profile binds every DDS socket to 127.0.0.1 (shared memory + UDP on loopback,
# unicast discovery, no multicast); rmw must keep it (SYSTEM_DEFAULT: its LOCALHOST range
# would add a UDP transport on every interface). A profile of your own is left alone.
# The nodes and the launcher apply the same (srm_stand.network), also for SRM_NETWORK=lab.
case "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" in
  ""|*/fastdds_local.xml|*/fastdds_replay.xml|*/fastdds_lab_*.xml)
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_srm_root/src/srm_stand/config/fastdds_local.xml"
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT ;;
  *)
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}" ;;
esac
export SRM_ROOT="$_srm_root"
unset _srm_root
