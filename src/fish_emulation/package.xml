<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_emulation</name>
  <version>0.1.0</version>
  <description>Stand-ins for the lab hardware: the robot's firmware on a pty swimming the reference plant (robot_emulator), the synthetic overhead camera (render_camera, camera_emulator) and the lens calibration on rendered checkerboards.</description>
  <maintainer email="fish-robot@example.org">fish robot control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_core</exec_depend>
  <exec_depend>fish_ros</exec_depend>
  <exec_depend>fish_fdm_sim</exec_depend>
  <exec_depend>fish_bridge</exec_depend>
  <exec_depend>fish_tracker</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-serial</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
