<!-- SPDX-License-Identifier: Apache-2.0 -->
<launch>
  <!-- Camera frames on image_raw (or a local camera/video: source:=camera:0) to
       hand/landmarks, head/pose and hand/state. -->
  <arg name="source" default="" description="'' = image_raw topics; camera:N; or a video file"/>
  <arg name="mirror" default="true" description="mirror frames as the training data was"/>
  <arg name="debug_image" default="false" description="publish landmark_node/debug_image"/>
  <arg name="landmark_params" default="$(find-pkg-share rov_teleop_perception)/config/landmark.yaml"/>
  <arg name="gesture_params" default="$(find-pkg-share rov_teleop_perception)/config/gesture.yaml"/>
  <node pkg="rov_teleop_perception" exec="landmark_node" name="landmark_node" output="screen">
    <param from="$(var landmark_params)"/>
    <param name="source" value="$(var source)"/>
    <param name="mirror" value="$(var mirror)"/>
    <param name="publish_debug_image" value="$(var debug_image)"/>
  </node>
  <node pkg="rov_teleop_perception" exec="gesture_node" name="gesture_node" output="screen">
    <param from="$(var gesture_params)"/>
  </node>
</launch>
