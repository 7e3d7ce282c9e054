<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS settings of every process `uam run` starts (FASTRTPS_DEFAULT_PROFILES_FILE).
     QoS stays the code's (RMW_FASTRTPS_USE_QOS_FROM_XML is not set). Two changes from the
     defaults, both for a reader in another process that takes a whole graph's messages
     (the recorder): a shared-memory transport with room for bursts (segment 8 MiB, a port
     queue of 4096 messages, against 512 KiB and 512), so that a burst is not dropped at the
     transport; and a heartbeat every 20 ms instead of 3 s, so that what was dropped is
     repaired at once. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>uam_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>
        <port_queue_capacity>4096</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>uam_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="uam_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>uam_shm</transport_id>
          <transport_id>uam_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="uam_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>20000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
