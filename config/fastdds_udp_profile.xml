<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of a run across hosts (the launcher option "peers" of run_swarm.py sets it as
  FASTRTPS_DEFAULT_PROFILES_FILE of every process, the recorder's too). UDPv4 only:
  shared memory cannot reach another host, and with it off every sample between two
  processes crosses the network, also between processes of one host.
  Discovery: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (multicast on the local network) and
  ROS_STATIC_PEERS (unicast to the listed hosts), both set by the launcher.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
      <!-- A 755 KB camera frame goes as 64 KB fragments; larger socket buffers keep a burst of frames. -->
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <!-- Unicast discovery of a static peer reaches participant ids 0..99 of the domain on that host
           (as config/fastdds_profile.xml: every participant of the largest swarm on one host). -->
      <maxInitialPeersRange>100</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="swarm_formation_udp_participant" is_default_profile="true">
    <rtps>
      <!-- A participant announces itself every 0.1 s for its first 3 s (Fast DDS's default: 5 times,
           then every 3 s). The nodes of a run start over a second or two; one that came up after
           another's first half second waited for its next announcement: 2.7-3.1 s from the world's
           start to all nodes matched, 0.9-1.4 s with this (docs/ROS.md, "DDS profile and performance"). -->
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>udp</transport_id>
      </userTransports>
    </rtps>
  </participant>
  <!-- As config/fastdds_profile.xml: a heartbeat every 0.1 s while a sample is unacknowledged. -->
  <data_writer profile_name="swarm_formation_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
