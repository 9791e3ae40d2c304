<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>doggo_hw</name>
  <version>0.1.0</version>
  <description>Hardware drivers for the real Doggo: MPU9250 IMU node (smbus2) and ODrive V3.5 joint bridge, with device emulators.</description>
  <maintainer email="doggo-balance@example.org">Doggo balance developers</maintainer>
  <license>MIT</license>

  <exec_depend>doggo_policy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-smbus2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>imufusion</exec_depend>
  <exec_depend>odrive</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
