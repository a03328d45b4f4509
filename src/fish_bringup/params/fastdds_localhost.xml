<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS transports for a graph on one machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST): shared
  memory with segments large enough for a 640 x 480 BGR camera frame (921 KB; Fast DDS's default
  512 KB segment sends it over UDP fragments instead: ~13 ms a frame here against ~2.5 ms), and
  UDPv4 on the loopback interface only. The start scripts (fish_launch.ros_env) use this file
  unless FASTRTPS_DEFAULT_PROFILES_FILE is set; for `ros2 run`, export
  FASTRTPS_DEFAULT_PROFILES_FILE=<this file>. Not for a graph across machines (it never leaves 127.0.0.1).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>fish_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>fish_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="fish_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>fish_shm</transport_id>
          <transport_id>fish_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
