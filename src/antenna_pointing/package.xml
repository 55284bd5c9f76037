<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>antenna_pointing</name>
  <version>0.1.0</version>
  <description>Antenna pointing nodes: trajectory_predict, position_controller, velocity_loop_plant, wind_disturbance, rf_sensor, tlc_lookup (Gawronski, Modeling and Control of Antennas and Telescopes). Also needs from pip: control, slycot, sgp4, pyerfa, palpy, mcap.</description>
  <maintainer email="antenna-pointing@example.org">antenna_pointing developers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>antenna_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>std_srvs</depend>
  <depend>builtin_interfaces</depend>
  <depend>rosgraph_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rosidl_runtime_py</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
