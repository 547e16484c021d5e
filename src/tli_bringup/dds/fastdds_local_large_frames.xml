<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (rmw_fastrtps_cpp) profile for a TLI graph on ONE machine with a camera whose frame
  sets are large. Fast DDS's shared-memory transport gives each participant a 512 kB segment by
  default, less than a 320x240 rgb8 image (230 kB) and its 32FC1 depth (307 kB) together, and
  frame sets get lost between the camera's process and perception's (scripts/bench_perception.py
  counts them; the README's "Large frames over Fast DDS" has the figures). Here every
  participant gets a 2 MB segment (a few frame sets; 2 MB per process also fits Docker's
  default 64 MB /dev/shm) and UDP stays on the loopback interface (nothing leaves the machine;
  for a graph spread over machines, raise segment_size in your own profile instead).
  Opt in with:
      export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix tli_bringup)/share/tli_bringup/dds/fastdds_local_large_frames.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tli_shm_large</transport_id>
      <type>SHM</type>
      <segment_size>2097152</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>tli_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tli_local_large_frames" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>tli_shm_large</transport_id>
        <transport_id>tli_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
