<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>omni_msgs_util</name>
  <version>0.1.0</version>
  <description>Message conversions, MCAP bag recording in rosbag2 format, replay and bag analysis for the omni-ddpg system.</description>
  <maintainer email="maintainers@omni-ddpg.org">omni-ddpg maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Bottom of the package stack: depends on no other omni package. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- tf_out publishes /tf; imported only when a node publishes TF -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- recorder_node records /diagnostics, importing the message class by its name -->
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- The Python mcap library (import mcap) and zstandard (reading zstd-compressed bag
       files) have no rosdep key: install them with pip from requirements.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
