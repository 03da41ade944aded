<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_video</name>
  <version>0.1.0</version>
  <description>The ROV camera as a BlueROV2 streams it: H.264 in RTP over UDP (RFC 6184, payload 96, UDP 5600). A low-latency sender (PyAV libx264) for the simulator and for video files, and video_node, which receives such a stream from a vehicle or the simulator and publishes camera/image_raw, camera/image_raw/compressed and camera/camera_info with diagnostics.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>rov_teleop_perception</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <!-- PyAV (FFmpeg with libx264 inside the wheel): pip-installed from
         requirements-ros.txt. -->
    <pip_depend>av</pip_depend>
  </export>
</package>
