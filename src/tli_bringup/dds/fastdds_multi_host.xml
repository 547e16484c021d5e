<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (rmw_fastrtps_cpp) profile for a TLI graph spread over several hosts (a robot and a
  workstation, Wi-Fi). docs/multi-host.md explains it; in short:

  - DDS never depends on a whole multi-fragment UDP datagram arriving. Without this profile a
    26 kB Recall answer is sent as one UDP datagram of about 18 IP fragments; losing any one
    loses the datagram, and a resend is the whole datagram again (at 30 % packet loss almost
    none arrives). Here the UDP transport sends at most 1400 bytes per datagram (under the
    1500-byte Ethernet / Wi-Fi MTU, with room for a VPN header), so DDS fragments the sample
    itself (DATA_FRAG) and repeats only the fragments that were lost.
  - Writers announce what they sent every 100 ms (Fast DDS's default is 3 s), so a lost
    fragment is asked for and repeated within a fraction of a second, not seconds.
  - Shared memory stays on for the nodes on the same host. Fast DDS 2.14 cuts every sample of
    a participant at the smallest message size of its transports, so shared-memory samples
    are cut at 1400 bytes too: a 640x480 colour + depth frame set is about 1,500 pieces. The
    shared-memory port therefore queues 16384 pieces (Fast DDS's default of 512 overflows and
    drops frame sets) in a 4 MB segment per process, so that shared memory carries what it
    carries without this profile; the cost is CPU (scripts/bench_perception.py,
    docs/multi-host.md has the figures).

  Opt in on every host with:
      export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix tli_bringup)/share/tli_bringup/dds/fastdds_multi_host.xml
      export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET   # or LOCALHOST + ROS_STATIC_PEERS
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tli_shm</transport_id>
      <type>SHM</type>
      <segment_size>4194304</segment_size>
      <port_queue_capacity>16384</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>tli_udp_mtu</transport_id>
      <type>UDPv4</type>
      <maxMessageSize>1400</maxMessageSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tli_multi_host" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>tli_shm</transport_id>
        <transport_id>tli_udp_mtu</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="tli_multi_host_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
