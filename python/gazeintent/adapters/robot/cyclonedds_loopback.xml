<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS configuration for talking to ROS 2 nodes on THIS machine only: the same settings
  gazeintent uses for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the default, and for the
  localhost command-line flag (gazeintent.robot.dds_link.cyclonedds_config; a test keeps the two equal).
  gazeintent's own commands do not need this file. It is for other Cyclone DDS programs that
  should join them over loopback, e.g. a ROS 2 tool with rmw_cyclonedds_cpp on Humble
  (CYCLONEDDS_URI=file://.../cyclonedds_loopback.xml ros2 topic echo /joint_states).
  Loopback interface, no multicast, discovery by unicast to 127.0.0.1 with automatic participant
  indices (needed when multicast is off, so peers find each other on well-known ports).
  For a robot on another machine see docs/robot.md (ROS_STATIC_PEERS=<robot PC>).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
