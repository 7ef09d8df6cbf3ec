<?xml version="1.0" encoding="UTF-8" ?>
<!--
  trampoline_quadruped's default Fast DDS profile under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  (applied by trampoline_quadruped/ros/dds_profile.py unless you set
  FASTRTPS_DEFAULT_PROFILES_FILE yourself or TRAMPOLINE_DDS_PROFILE=off).

  Every participant announces its topics on UDPv4 127.0.0.1 only. rmw_fastrtps still gives
  it a shared-memory transport, but with no shared-memory locator announced no process opens
  another's port, so Fast DDS's 333 ms port health check never holds a publisher.
  Why and the figures: docs/PERFORMANCE.md, "No shared memory between the graph's processes".
  Discovery (metatraffic) is left as rmw_fastrtps sets it for the localhost range.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="trampoline_localhost_udp" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
