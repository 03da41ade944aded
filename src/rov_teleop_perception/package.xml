<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_teleop_perception</name>
  <version>0.1.0</version>
  <description>Hand landmarks, head pose and the hand-gesture classifier from camera images of the operator.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <!-- record_landmarks reads bags with its reader -->
  <exec_depend>rov_bag_tools</exec_depend>
  <!-- landmark node, offline runner, recorder -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- face_tracker reads a MediaPipe graph config (protobuf text format) -->
  <exec_depend>python3-protobuf</exec_depend>
  <!-- mediapipe 0.10.14, ai-edge-litert and rosbags come from PyPI (requirements-ros.txt):
       no rosdep keys, declared as pip_depend below -->
  <!-- gesture node and model (.npz weights run with numpy; training and torch are
       rov_gesture_training's) -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>ament_index_python</test_depend>
  <!-- matplotlib's sample portrait: a real face for the head-pose node test -->
  <test_depend>python3-matplotlib</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <pip_depend>mediapipe</pip_depend>
    <pip_depend>ai-edge-litert</pip_depend>
    <pip_depend>rosbags</pip_depend>
  </export>
</package>
