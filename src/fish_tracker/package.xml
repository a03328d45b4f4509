<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_tracker</name>
  <version>0.1.0</version>
  <description>Overhead-camera tracker: ArUco marker detection refined by pattern alignment, pixel->tank calibration, a constant-velocity Kalman filter, tracker_node publishing the robot's Odometry, and a synthetic overhead camera for tests and benchmarks.</description>
  <maintainer email="fish-robot@example.org">fish robot control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_core</exec_depend>
  <exec_depend>fish_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
