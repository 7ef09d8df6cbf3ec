<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Deeper shared-memory buffers for Fast DDS (the rmw of ROS 2 Jazzy), for a graph whose
  processes may wait for a core: a recorder in a process of its own on a loaded robot
  computer loses best-effort samples (the sensor topics) while it does not run, once the
  default buffers are full (a 512-message listening port and a 512 KiB segment per
  process: about 175 ms of the twin's traffic). With this profile in EVERY process of the
  graph (the writers' segments matter as much as the reader's port) a recorder stopped
  for 1.0 s lost none; 0.3 s cost 32-107 samples without it (docs/recording.md,
  tools/recorder_stall.py).

  Use (Fast DDS 2.x reads FASTRTPS_DEFAULT_PROFILES_FILE; 3.x FASTDDS_DEFAULT_PROFILES_FILE),
  before starting the nodes:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_shm_deep.xml
    export FASTDDS_DEFAULT_PROFILES_FILE=$FASTRTPS_DEFAULT_PROFILES_FILE

  Cost: an 8 MiB shared-memory segment per process (/dev/shm). The UDPv4 transport is
  Fast DDS's default one: other machines are reached as without this file, and
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST still keeps discovery on this machine (measured:
  no packet on eth0 during a run).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>trampoline_shm_deep</transport_id>
        <type>SHM</type>
        <port_queue_capacity>8192</port_queue_capacity>
        <segment_size>8388608</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>trampoline_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="trampoline_shm_deep" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>trampoline_shm_deep</transport_id>
          <transport_id>trampoline_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
