<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for viewplan_ros: a 32 MB shared-memory segment so that 2 MB point
  clouds (430 x 300 x 16 B) go through shared memory without being dropped or delayed
  (the default segment is too small: 17-50 ms latency and losses, see SPEC §10).
  UDPv4 stays for discovery. A new participant announces itself every 100 ms for its
  first 3 s (default: 5 times, then every 3 s), so a node that starts after its peers is
  found in well under a second instead of at the next 3 s announcement.
  launch_scripts/env.sh and the graph launcher point FASTRTPS_DEFAULT_PROFILES_FILE here
  unless it is already set.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>viewplan_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>viewplan_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="viewplan_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>viewplan_shm</transport_id>
        <transport_id>viewplan_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
