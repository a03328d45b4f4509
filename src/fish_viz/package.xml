<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fish_viz</name>
  <version>0.1.0</version>
  <description>Watching a run live: visualization_msgs markers of the tank, the robot, the reference, the plan and
    the path (live_view), and a relay that serves the graph's topics to the Foxglove app over a local WebSocket
    (foxglove_relay, foxglove-sdk); a Foxglove layout.</description>
  <maintainer email="fish-robot@example.org">fish robot control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fish_core</exec_depend>
  <exec_depend>fish_ros</exec_depend>
  <exec_depend>fish_record</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- foxglove-sdk (PyPI, no rosdep key): requirements.txt -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
