<?xml version="1.0"?>
<!-- Real rig: IMU + ODrive hardware nodes, vibrating bench driver, balance policy, tilt monitor.
     ros2 launch doggo_policy rig.launch.xml port:=/dev/bench_due
     Start-up order (docs/rig.md, step 6): the boards arm and hold their pose until balance's
     first command; imu_node estimates its gyro bias on the still robot; bench_node homes and
     starts only when /odrive_node/ready, /imu_node/ready and /balance/running are all true
     (its interlock) and stops when one turns false; tilt_monitor's warm-up counts from
     /balance/running. -->
<launch>
  <arg name="config" default="$(find-pkg-share doggo_hw)/config/odrive.yaml"
       description="ODrive node configuration file"/>
  <arg name="port" default="/dev/bench_due" description="bench controller serial port (udev symlink, docker/udev/99-doggo.rules)"/>
  <arg name="baud" default="115200" description="bench controller baud rate"/>
  <arg name="policy" default="$(find-pkg-share doggo_policy)/policies/doggo_balance.pt"/>
  <arg name="max_tilt_deg" default="35.0" description="safe-hold trunk tilt limit [deg]"/>
  <arg name="warmup_s" default="2.0" description="tilt monitor settle period [s], from balance running"/>
  <arg name="summary_json" default="" description="tilt monitor summary file (empty: none)"/>
  <arg name="imu_params" default="$(find-pkg-share doggo_hw)/config/imu_node.yaml"
       description="imu_node parameter file (calibration_file and the rest)"/>
  <arg name="imu_mount" default="$(var imu_params)"
       description="level_imu's output (mount_rpy), loaded after imu_params"/>

  <node pkg="doggo_hw" exec="imu_node" name="imu_node" output="screen"
        ros_args="--params-file $(var imu_params) --params-file $(var imu_mount) -p bias_after:=/odrive_node/ready"/>

  <node pkg="doggo_hw" exec="odrive_node" name="odrive_node" output="screen">
    <param name="config" value="$(var config)"/>
  </node>

  <node pkg="bench_driver" exec="bench_node" name="bench_node" output="screen">
    <param name="port" value="$(var port)"/>
    <param name="baud" value="$(var baud)"/>
    <param name="interlock" value="true"/>
  </node>

  <node pkg="doggo_policy" exec="balance" name="balance" output="screen">
    <param name="policy" value="$(var policy)"/>
    <param name="max_tilt_deg" value="$(var max_tilt_deg)"/>
  </node>

  <node pkg="doggo_policy" exec="tilt_monitor" name="tilt_monitor" output="screen">
    <param name="warmup_s" value="$(var warmup_s)"/>
    <param name="warmup_from" value="running"/>
    <param name="summary_json" value="$(var summary_json)"/>
  </node>
</launch>
