"""The sim node: the simulation behind the rig's ROS topics."""
