<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_sim</name>
  <version>0.1.0</version>
  <description>Kinematic BlueROV2 and Newton gripper that speak MAVLink like ArduSub, and the session tools (bag record and replay, the teleoperation demo) that stand in for hardware and for the operator.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- session_generate encodes the frames of a video as JPEG (image-level sessions). -->
  <exec_depend>python3-opencv</exec_depend>
  <!-- rosbags (bag_record, bag_play, session_generate) has no rosdep key:
       it comes from requirements-ros.txt. -->
  <!-- teleop_demo, teleop_composed and chain_regress run the whole chain. -->
  <exec_depend>rov_mavlink_bridge</exec_depend>
  <exec_depend>rov_teleop_mapping</exec_depend>
  <exec_depend>rov_teleop_perception</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
