<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the recorder (FASTRTPS_DEFAULT_PROFILES_FILE of its process only).
  The transports are those of config/fastdds_profile.xml (16 MB SHM segment for camera
  frames, UDPv4 for discovery). What differs: the recorder announces itself every 0.2 s
  instead of every 3 s. Measured: with the default period a node started after the
  recorder was often matched only at its next announcement, up to 3 s later, and a
  lock-step run of a few seconds could end before the recorder had seen it at all.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_16mb</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <!-- As config/fastdds_profile.xml: a slow listener is not a dead port. -->
      <healthy_check_timeout_ms>10000</healthy_check_timeout_ms>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
      <!-- See config/fastdds_profile.xml: discovery reaches participants 0..99 of the domain. -->
      <maxInitialPeersRange>100</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="swarm_formation_recorder" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>20</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>shm_16mb</transport_id>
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
