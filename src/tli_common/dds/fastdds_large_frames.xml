<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (rmw_fastrtps_cpp) profile for processes that send camera frames: the transports
  Fast DDS uses by default (shared memory between processes on one host, UDP to other hosts
  and as the fallback), with a 32 MB shared-memory segment instead of 512 kB.

  Fast DDS keeps the shared-memory buffers of a sample in the SENDER's segment, and overwrites
  the oldest ones it needs once the segment is full, whether the receiver has read them or not.
  One 640x480 rgb8 image is 0.9 MB and its 32FC1 depth 1.2 MB: with the default 512 kB segment
  most frame sets are lost between a camera driver and its subscribers, on any receiver.
  32 MB hold about five 1280x720 colour + depth sets (6.5 MB each) and fifteen 640x480 ones.
  The segment is a file in /dev/shm whose pages are used only as frames pass through it.

  Every TLI node uses this profile unless you give Fast DDS your own (FASTRTPS_DEFAULT_PROFILES_FILE
  or FASTDDS_DEFAULT_PROFILES_FILE, a DEFAULT_FASTRTPS_PROFILES.xml in the working directory) or
  run another RMW. A camera driver started outside TLI needs it too (docs/cameras.md):
      FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix tli_common)/share/tli_common/dds/fastdds_large_frames.xml ros2 launch realsense2_camera rs_launch.py
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>tli_shm_large_frames</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>tli_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="tli_large_frames" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>tli_shm_large_frames</transport_id>
        <transport_id>tli_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
