<?xml version="1.0" encoding="UTF-8" ?>
<!-- antenna_pointing: DDS on this machine only (UDP on loopback, shared memory) -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>antenna_pointing_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>antenna_pointing_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="antenna_pointing_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>antenna_pointing_udp_loopback</transport_id>
          <transport_id>antenna_pointing_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
