<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rov_tether</name>
  <version>0.1.0</version>
  <description>The tether between topside and ROV made real and measurable: a userspace impairment relay for UDP and TCP (delay with jitter, random and Gilbert-Elliott loss, duplication, reordering, a bandwidth cap, scheduled outages) with YAML profiles and per-direction counters, and helpers that put the two hosts in Linux network namespaces joined by a veth pair.</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rov_common</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the probes and the trace analysis: the rig's operator, vehicle and DDS ends -->
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- iproute2 gives `ip netns` for the two-host rigs (the tests and the benchmark). -->
  <exec_depend>iproute2</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <exec_depend>rov_sim</exec_depend>
  <exec_depend>rov_mavlink_bridge</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
