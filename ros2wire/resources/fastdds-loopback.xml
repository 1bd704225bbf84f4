<?xml version="1.0" encoding="UTF-8" ?>
<!--
  trailer-twin's Fast DDS profile for ROS 2 nodes on rmw_fastrtps_cpp (rclpy, ros2 CLI) that talk
  to the twin or to nav on this machine: loopback only. Fast DDS's built-in transports (UDPv4 on
  every interface with multicast discovery, and shared memory) are off; one UDPv4 transport bound
  to 127.0.0.1 carries everything, discovery goes by unicast to the initial peer 127.0.0.1.
  Use it with
    FASTDDS_DEFAULT_PROFILES_FILE=<this file>
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp
  (docs/ros2.md, "With a real ROS 2 robot", says what to set on a robot instead).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udpv4</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- Cyclone DDS participants take participant indices 0..32 (cyclonedds-loopback.xml):
             probe that many unicast ports on the initial peer -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="trailer_twin_loopback" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>loopback_udpv4</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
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
</dds>
