<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The workspace's default Fast DDS profile (tools/env.sh selects it with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT when you have chosen no discovery settings of
  your own): discovery and data stay on this machine, over UDP on 127.0.0.1 only.

  Why not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: with it, rmw_fastrtps always adds its
  shared-memory transport, and a node restarted after a SIGKILL reuses its predecessor's
  participant id and shared-memory port; in 12 of 162 restarts (docs/dds.md) it then never
  receives large best-effort messages again (sensor_msgs/Image, BinauralAudio), while small ones
  still arrive. It also binds its sockets to 0.0.0.0; this profile binds them to 127.0.0.1.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>avgen_localhost_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <!-- participants on this machine found through unicast initial peers (no multicast) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="avgen_localhost_udp" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports><transport_id>avgen_localhost_udp</transport_id></userTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
