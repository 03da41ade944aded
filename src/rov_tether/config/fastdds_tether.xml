<?xml version="1.0" encoding="UTF-8" ?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  Fast DDS profile for ROS processes whose reliable topics cross a tether (the bridge on
  the companion computer, the console topside; docs/tether.md, "ROS across the tether").
  A reliable writer repairs a lost sample only after a HEARTBEAT tells the reader what it
  missed. Fast DDS sends one every 3 s by default (it piggybacks one on each sample only
  while the writer's history is full), so over a 200 ms tether a repair took up to 3.3 s,
  and reliable delivery in order held every later sample behind it. With a 100 ms period
  the repair is one round trip plus up to 100 ms; a writer sends it only while a reader has
  not acknowledged everything, so an idle or clean link costs nothing.
  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/rov_tether/config/fastdds_tether.xml
  It matters in the publishing process (the writer sends the heartbeats).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="tether_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
