<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of simulated sessions: every socket on 127.0.0.1, nothing on the network.
  Set by hvroc_ros.run.dds_profile (FASTRTPS_DEFAULT_PROFILES_FILE) together with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT: with LOCALHOST, rmw_fastrtps adds a UDPv4
  transport of its own that binds 0.0.0.0 and the external address again.
  Checked with the Fast DDS 2.14.5 of ROS 2 Jazzy (test/run/test_sockets.py).
  - UDPv4 restricted to the loopback interface (<interfaces><allowlist>, which replaces the
    deprecated <interfaceWhiteList>), plus shared memory; no builtin transports.
  - Unicast locators on 127.0.0.1 only, so no multicast socket on 0.0.0.0:7400+250*domain;
    discovery goes to the initial peers on 127.0.0.1 instead. A peer without a port means the
    well-known ports of participant ids 0 .. maxInitialPeersRange-1: Fast DDS's default of 4 splits
    a graph of more participants into groups that see only each other; a session has
    about 10 with the probe, so 32. At domain 101 the highest port is 7400+250*101+10+2*31 = 32722,
    below Linux's ephemeral range.
  - A participant announces itself every 0.5 s, not Fast DDS's 3 s: another participant learns
    of it from these announcements only, so a session's domain probe (hvroc_ros.run.domain) sees
    a running session's nodes within a few periods, where with 3 s a 1 s probe can see none.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hvroc_loopback_udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>hvroc_loopback_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="hvroc_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hvroc_loopback_udp</transport_id>
          <transport_id>hvroc_loopback_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
