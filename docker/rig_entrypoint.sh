#!/usr/bin/env bash
# Entry point of the rig image: `rig` runs the rig graph (launch/rig.launch.xml); anything
# else is executed as a command inside the ROS + venv environment.
set -e
. /opt/ros/jazzy/setup.bash
. /opt/doggo-venv/bin/activate
. /doggo/ros2_ws/install/setup.bash
if [ "${1:-rig}" = "rig" ]; then
  shift || true
  exec ros2 launch doggo_policy rig.launch.xml "$@"
fi
exec "$@"
