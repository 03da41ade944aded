<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_teleop_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the ROV head-and-hand teleoperation chain: launch files and parameter sets, the chain runner, the main job (teleop_demo), the composed process, operator-session generation, the golden regression and its report, and the whole-chain tests. The only package that depends on all the others.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>rov_bag_tools</exec_depend>
  <exec_depend>rov_sim</exec_depend>
  <exec_depend>rov_mavlink_bridge</exec_depend>
  <exec_depend>rov_tether</exec_depend>
  <exec_depend>rov_teleop_mapping</exec_depend>
  <exec_depend>rov_teleop_perception</exec_depend>
  <exec_depend>rov_teleop_console</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- the console's whole-chain test drives Debian's chromium with selenium -->
  <test_depend>python3-selenium</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
