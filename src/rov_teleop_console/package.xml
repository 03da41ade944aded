<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_teleop_console</name>
  <version>0.1.0</version>
  <description>The operator console: a browser page served by a ROS node (aiohttp HTTP and WebSocket server in its own thread) that shows the annotated operator camera, the gesture, the engaged state, the commands, the vehicle, the link and the simulator, and arms, disarms, changes mode and recalibrates through the bridge's and the mapping node's services. It never sends motion.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-aiohttp</exec_depend>
  <test_depend>python3-matplotlib</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- selenium: test/console_testing, the test support (not installed): its browser
       fixtures drive Debian's chromium and chromium-driver for this package's tests,
       rov_teleop_bringup's console chain test and benchmarks/bench_console.py. -->
  <test_depend>python3-selenium</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
