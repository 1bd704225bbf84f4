<?xml version="1.0" encoding="UTF-8"?>
<!--
  trailer-twin's default Cyclone DDS configuration: loopback only.
  Every participant binds to 127.0.0.1, sends no multicast (discovery included) and finds its
  peers by unicast on 127.0.0.1. Used by tests, CI, `make` targets and by `twin serve` /
  `nav run --robot ros2` whenever CYCLONEDDS_URI is not set. A real deployment sets its own
  CYCLONEDDS_URI (the robot's network interface, its peers) and that is always respected.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1" multicast="false"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
    <Compatibility>
      <!-- interop with Fast DDS (ROS 2's default RMW): Cyclone rejects the XTypes type objects
           Fast DDS sends for every type that holds an array or a sequence, so those endpoints
           never match; 1.15 (eProsima's vendor id) tells Cyclone to match Fast DDS endpoints by
           type name alone, as DDS did before XTypes. docs/ros2.md, "Interoperability". -->
      <IgnoreTypeInformation>1.15</IgnoreTypeInformation>
    </Compatibility>
    <Internal>
      <!-- a deleted writer waits at most this long for unacknowledged samples (default 1 s);
           the stack already waits for its final zero command to be acknowledged -->
      <WriterLingerDuration>0.2 s</WriterLingerDuration>
    </Internal>
  </Domain>
</CycloneDDS>
