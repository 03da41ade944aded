<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_bag_tools</name>
  <version>0.1.0</version>
  <description>Record, play and inspect rosbag2 bags (sqlite3 and MCAP) without rosbag2: bag_record, bag_play and bag_info, for any ROS 2 stack. Reads what the real ros2 bag wrote, raw CDR where a type is not known.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <!-- No rosdep key: pip-installed from requirements-ros.txt (a test checks both). -->
    <pip_depend>rosbags</pip_depend>
    <!-- mcap brings lz4 (used through mcap) and zstandard. -->
    <pip_depend>mcap</pip_depend>
  </export>
</package>
