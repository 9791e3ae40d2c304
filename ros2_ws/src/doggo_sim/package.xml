<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>doggo_sim</name>
  <version>0.1.0</version>
  <description>PyBullet simulation of Stanford Doggo on a 3-DoF vibrating bench: Gymnasium env, evaluation, SAC training and the sim node.</description>
  <maintainer email="doggo-balance@example.org">Doggo balance developers</maintainer>
  <license>MIT</license>

  <exec_depend>doggo_policy</exec_depend>
  <exec_depend>bench_driver</exec_depend>
  <exec_depend>doggo_hw</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pybullet</exec_depend>
  <exec_depend>python3-gymnasium</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-stable-baselines3</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
