<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_msgs_tools</name>
  <version>0.1.0</version>
  <description>Recorder to rosbag2-compatible MCAP, crash repair, replay, bag info and offline gait comparison.</description>
  <maintainer email="maintainers@quad-bg-sim.org">quad_bg_sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>quad_bg_sim</exec_depend>
  <exec_depend>quad_gait</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- mcap and mcap-ros2-support (PyPI only) come from requirements.txt, like the pinned
       zstandard and lz4; optional, PyPI only: foxglove-sdk (live's WebSocket server) and
       imageio-ffmpeg (animate's .mp4 where the system has no ffmpeg) -->
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>std_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
