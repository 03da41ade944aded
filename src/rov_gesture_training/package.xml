<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_gesture_training</name>
  <version>0.1.0</version>
  <description>Training and evaluation of the hand-gesture classifier (torch): train_gesture, evaluate_gesture, leave-one-recording-out scores, the augmentation ablation. The nodes run the exported weights with numpy and need none of this.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <!-- the programs' arguments (remove_ros_args) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <!-- the classifier, its features and the keypoint datasets -->
  <exec_depend>rov_teleop_perception</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
