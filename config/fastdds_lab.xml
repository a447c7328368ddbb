<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of sessions on the lab network (a real robot, or nodes on several machines):
  UDPv4 on the lab interface only (config/dds.yaml, lab_interface), plus shared memory;
  multicast discovery stays on, on that interface. Set by hvroc_ros.run.dds_profile, which puts
  the interface into HVROC_DDS_INTERFACE: Fast DDS 2.x expands ${VAR} in element text, but not
  in the name attribute of <interfaces><allowlist><interface>, so this uses the deprecated
  <interfaceWhiteList> (an IPv4 address or an interface name; checked with Fast DDS 2.14.5, both
  kinds). Fast DDS 3.x removed <interfaceWhiteList>: there, write the address into an
  <allowlist> instead.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hvroc_lab_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>${HVROC_DDS_INTERFACE}</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>hvroc_lab_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="hvroc_lab" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hvroc_lab_udp</transport_id>
          <transport_id>hvroc_lab_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
