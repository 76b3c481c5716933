<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS 2.14 (ROS 2 Jazzy) profile of calib_ros for a graph on one host: the demo, the tests
  and calibration.launch.py load it (export FASTRTPS_DEFAULT_PROFILES_FILE=<this file>; Fast DDS
  2.x ignores the 3.x name FASTDDS_DEFAULT_PROFILES_FILE). Load it in every process of the graph,
  the ros2 CLI included.

  - Shared memory and UDPv4 on 127.0.0.1 only: nothing leaves the host.
  - Participants announce themselves every 250 ms (default 3 s) and five times in the first
    250 ms, so a process that starts late (a CLI call, a test's client) discovers the running
    nodes in well under a second instead of up to 3 s.
  - Writers heartbeat every 100 ms (default 3 s), so reliable data lost in a burst is resent
    at once.
  Measured with the ros2cli kit: a fresh CLI process sees a running node in 0.34-0.47 s with it,
  0.2-2.9 s without.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_local</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_local</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="calib_ros_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_local</transport_id>
          <transport_id>udp_local</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>10</sec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
            <initialAnnouncements>
              <count>5</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="calib_ros_fast_heartbeat" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
