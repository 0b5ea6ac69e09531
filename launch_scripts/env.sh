# Source me: the environment every viewplan_ros process runs in (venv, ROS isolation,
# the Fast DDS profile for large clouds, tcmalloc for faster training when present).
VIEWPLAN_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export PATH="$VIEWPLAN_ROOT/.venv/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 101) + 1 ))}"
if [ -f "$VIEWPLAN_ROOT/viewplan_ros/config/fastdds_large_clouds.xml" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$VIEWPLAN_ROOT/viewplan_ros/config/fastdds_large_clouds.xml}"
fi
