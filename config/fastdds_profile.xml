<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of swarm_formation runs (FASTRTPS_DEFAULT_PROFILES_FILE, set by
  scripts/run_swarm.py). A 512x492 bgr8 frame is 755 KB; Fast DDS's default
  shared-memory segment is 512 KB, so frames would fall back to fragmented UDP.
  A 16 MB segment carries several frames per participant through SHM.
  UDPv4 stays for discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keeps it on loopback).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_16mb</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <!-- A process that opens another's port checks that its listeners respond; after this long
           it declares the port dead, removes it and makes a new one, and the live owner is left
           listening to the removed one (deaf; the next to open the port logs "Failed init_port ...
           open_and_lock_file failed"). The default, 1 s, is too short on a machine busy starting
           35 processes: docs/ROS.md, "Shared-memory ports declared dead". -->
      <healthy_check_timeout_ms>10000</healthy_check_timeout_ms>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
      <!-- Discovery on localhost is unicast: a participant announces itself to the ports of
           participant ids 0..N-1 of the domain only, and two participants above N never find
           each other. rmw_fastrtps's LOCALHOST setting uses N = 32; a run of M robots has
           2 M + 3 participants, so at M = 16 the last robot's two nodes could stay deaf to each
           other (docs/ROS.md, "Discovery of many participants"). This transport comes first, so
           its N is the one used. 100 stays below the 120 ids a domain's ports leave room for. -->
      <maxInitialPeersRange>100</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="swarm_formation_participant" is_default_profile="true">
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
        <transport_id>shm_16mb</transport_id>
        <transport_id>udp</transport_id>
      </userTransports>
    </rtps>
  </participant>
  <!-- Every writer: a reliable writer asks its readers to acknowledge (a heartbeat) every 0.1 s
       while some sample is unacknowledged, not every 3 s (Fast DDS's default). The world's end
       waits until its readers (the recorder) acknowledge every frame: with the default it waited
       one or two heartbeat periods, seconds of every run, for nothing. -->
  <data_writer profile_name="swarm_formation_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
