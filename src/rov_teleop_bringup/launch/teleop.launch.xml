<!-- SPDX-License-Identifier: Apache-2.0 -->
<launch>
  <!-- The whole teleoperation chain. Against the simulator by default; for a vehicle:
       ros2 launch rov_teleop_bringup teleop.launch.xml use_sim:=false connection:=udpin:0.0.0.0:14550
       The main job (teleop_demo) and the composed process read this file too
       (rov_teleop_bringup.graph): it is the one description of the graph. The vehicle side
       comes first, so there is a vehicle to talk to. -->
  <arg name="use_sim" default="true" description="start rov_sim as the vehicle"/>
  <arg name="connection" default="tcp:127.0.0.1:5760"
       description="MAVLink URL of the vehicle (pymavlink or mavros style)"/>
  <arg name="camera" default="true"
       description="run the landmark node on image_raw (false: landmarks come from a bag)"/>
  <arg name="rov_camera" default="false"
       description="receive the ROV's camera (RTP/H.264 over UDP, as BlueOS sends it) with video_node"/>

  <node pkg="rov_sim" exec="sim_node" name="sim_node" if="$(var use_sim)">
    <param from="$(find-pkg-share rov_sim)/config/sim.yaml"/>
  </node>
  <!-- The bridge is the one node that must never stay down: a respawned bridge takes the
       vehicle's mode and arming from its heartbeat, and ArduSub's pilot-input failsafe holds
       the vehicle neutral meanwhile. -->
  <node pkg="rov_mavlink_bridge" exec="bridge_node" name="mavlink_bridge" respawn="true"
        respawn_delay="1.0">
    <param from="$(find-pkg-share rov_mavlink_bridge)/config/bridge.yaml"/>
    <param name="connection" value="$(var connection)"/>
  </node>
  <node pkg="rov_teleop_mapping" exec="mapping_node" name="mapping_node">
    <param from="$(find-pkg-share rov_teleop_mapping)/config/mapping.yaml"/>
  </node>
  <node pkg="rov_teleop_perception" exec="gesture_node" name="gesture_node">
    <param from="$(find-pkg-share rov_teleop_perception)/config/gesture.yaml"/>
  </node>
  <node pkg="rov_teleop_perception" exec="landmark_node" name="landmark_node"
        if="$(var camera)">
    <param from="$(find-pkg-share rov_teleop_perception)/config/landmark.yaml"/>
  </node>
  <!-- The topside's receiver of the ROV's video: camera/image_raw, camera_info and the
       JPEG the console shows. With the simulator, sim_node's video_udp sends to it. -->
  <node pkg="rov_video" exec="video_node" name="video_node" if="$(var rov_camera)">
    <param from="$(find-pkg-share rov_video)/config/video_node.yaml"/>
  </node>
</launch>
