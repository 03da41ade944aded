<!-- SPDX-License-Identifier: Apache-2.0 -->
<launch>
  <!-- MAVLink bridge. thin:=true picks the low-bandwidth profile (config/bridge_thin.yaml).
       Respawned if it dies: the new one re-syncs armed state and mode from the vehicle's
       HEARTBEAT (it never re-arms), and the vehicle's FS_PILOT_TIMEOUT covers the gap. -->
  <arg name="connection" default="tcp:127.0.0.1:5760"
       description="vehicle link (tcp:host:port, udpin:host:port, /dev/ttyACM0:115200 ...)"/>
  <arg name="thin" default="false" description="low-bandwidth profile for thin links"/>
  <node pkg="rov_mavlink_bridge" exec="bridge_node" name="mavlink_bridge" output="screen"
        respawn="true" respawn_delay="1.0"
        unless="$(var thin)">
    <param from="$(find-pkg-share rov_mavlink_bridge)/config/bridge.yaml"/>
    <param name="connection" value="$(var connection)"/>
  </node>
  <node pkg="rov_mavlink_bridge" exec="bridge_node" name="mavlink_bridge" output="screen"
        respawn="true" respawn_delay="1.0"
        if="$(var thin)">
    <param from="$(find-pkg-share rov_mavlink_bridge)/config/bridge_thin.yaml"/>
    <param name="connection" value="$(var connection)"/>
  </node>
</launch>
