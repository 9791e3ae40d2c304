<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bench_driver</name>
  <version>0.1.0</version>
  <description>Arduino Due driver of the 3-DoF vibration bench (pyserial), its firmware and the shared disturbance profiles.</description>
  <maintainer email="doggo-balance@example.org">Doggo balance developers</maintainer>
  <license>MIT</license>

  <exec_depend>doggo_policy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-serial</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
