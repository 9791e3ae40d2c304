<?xml version="1.0"?>
<!-- Simulation: PyBullet sim node + balance policy + tilt monitor (+ optional recorder).
     ros2 launch doggo_policy sim.launch.xml delta_deg_s:=100.0 epsilon_deg:=90.0 record:=true -->
<launch>
  <arg name="delta_deg_s" default="100.0" description="bench phase rate delta [deg/s]"/>
  <arg name="epsilon_deg" default="90.0" description="bench phase interval epsilon [deg]"/>
  <arg name="disturbance" default="sine" description="sine | ramp | random | off"/>
  <arg name="seed" default="0" description="random seed of the sim"/>
  <arg name="lockstep" default="true" description="sim advances only when the command arrives"/>
  <arg name="use_sim_time" default="true" description="all nodes follow /clock"/>
  <arg name="policy" default="$(find-pkg-share doggo_policy)/policies/doggo_balance.pt"/>
  <arg name="max_tilt_deg" default="35.0" description="safe-hold trunk tilt limit [deg]"/>
  <arg name="warmup_s" default="0.0" description="tilt monitor settle period [s]"/>
  <arg name="summary_json" default="" description="tilt monitor summary file (empty: none)"/>
  <arg name="record" default="false" description="record the contract topics"/>
  <arg name="bag" default="doggo_sim_bag" description="bag directory of the recorder"/>

  <node pkg="doggo_sim" exec="sim_node" name="sim_node" output="screen">
    <param name="delta_deg_s" value="$(var delta_deg_s)"/>
    <param name="epsilon_deg" value="$(var epsilon_deg)"/>
    <param name="disturbance" value="$(var disturbance)"/>
    <!-- 1 s after the controller matched, so that the recorder also matches balance's commands -->
    <param name="start_delay_s" value="1.0"/>
    <param name="seed" value="$(var seed)"/>
    <param name="lockstep" value="$(var lockstep)"/>
  </node>

  <node pkg="doggo_policy" exec="balance" name="balance" output="screen">
    <param name="policy" value="$(var policy)"/>
    <param name="lockstep" value="$(var lockstep)"/>
    <param name="max_tilt_deg" value="$(var max_tilt_deg)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>

  <node pkg="doggo_policy" exec="tilt_monitor" name="tilt_monitor" output="screen">
    <param name="warmup_s" value="$(var warmup_s)"/>
    <param name="summary_json" value="$(var summary_json)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>

  <node pkg="doggo_policy" exec="record" name="record" output="screen" if="$(var record)">
    <param name="output" value="$(var bag)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
  </node>
</launch>
