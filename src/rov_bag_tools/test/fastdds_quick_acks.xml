<?xml version="1.0" encoding="UTF-8" ?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  Fast DDS profile for the bag_play processes of the replay tests (the tests pass it
  as FASTRTPS_DEFAULT_PROFILES_FILE to those processes only).
  bag_play waits, before it exits, until its reliable subscribers acknowledged every
  sample (BagPlayer.wait_for_acks: exiting would lose what they have not). A reader
  acknowledges when the writer's HEARTBEAT asks, and Fast DDS sends one every 3 s by
  default, so every replay ended about 3 s after its last message. With a 100 ms period it
  ends 0.1 s after. Nothing else changes: the same samples and the same acknowledgement;
  the other bag tests (and the chain's replays) keep Fast DDS's defaults.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="quick_acks_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
