<!-- SPDX-License-Identifier: Apache-2.0 -->
<launch>
  <arg name="params" default="$(find-pkg-share rov_teleop_mapping)/config/mapping.yaml"/>
  <node pkg="rov_teleop_mapping" exec="mapping_node" name="mapping_node" output="screen">
    <param from="$(var params)"/>
  </node>
</launch>
