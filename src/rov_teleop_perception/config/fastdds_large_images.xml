<?xml version="1.0" encoding="UTF-8" ?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  Fast DDS profile for processes that publish camera images on this machine (the camera
  driver, the landmark node's debug image, a bag player). Fast DDS's default shared-memory
  segment (512 kB) cannot hold one 640x480 bgr8 frame (921,600 bytes): the frame is then
  fragmented, and with best-effort QoS a 30 fps stream lost more than half of its frames
  between two idle processes (docs/perception.md). A 32 MB segment carries frames up to
  8 MB (1920x1080 bgr8 is 6.2 MB) whole. UDP stays for discovery and for other hosts.
  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/rov_teleop_perception/config/fastdds_large_images.xml
  It matters in the publishing process: its segment is where the frames are written.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large_images</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>8388608</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_default</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large_images</transport_id>
        <transport_id>udp_default</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
