<!-- SPDX-License-Identifier: Apache-2.0 -->
<launch>
  <!-- The simulated BlueROV2: MAVLink on tcp 5760 like ArduSub SITL, ground truth on ROS. -->
  <arg name="tcp_port" default="5760"/>
  <arg name="speed" default="1.0"/>
  <node pkg="rov_sim" exec="sim_node" name="sim_node" output="screen">
    <param from="$(find-pkg-share rov_sim)/config/sim.yaml"/>
    <param name="tcp_port" value="$(var tcp_port)"/>
    <param name="speed" value="$(var speed)"/>
  </node>
</launch>
