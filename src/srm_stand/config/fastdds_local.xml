<?xml version="1.0" encoding="UTF-8" ?>
<!-- srm-stand's default Fast DDS profile ("local" network mode; FASTRTPS_DEFAULT_PROFILES_FILE).

     Every participant keeps to this host at the socket level: the built-in transports are
     replaced by shared memory and a UDPv4 transport allowed on 127.0.0.1 only, so every UDP
     socket a node opens is bound to 127.0.0.1 (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST limits
     discovery, not where the sockets listen). The lab-network mode (docs/network.md) writes a
     profile of its own instead of this one.

     The data_writer profile is the replay's (it was fastdds_replay.xml): a 5 ms heartbeat
     period makes subscribers acknowledge promptly, which the as-fast-as-possible mode waits for
     (Publisher.wait_for_all_acked) so that no block is lost; the Fast DDS default (3 s) would
     stall it. Only timing is changed: QoS still comes from the nodes. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>srm_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>srm_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- participants per host and domain that the initial peers reach (rmw uses 32 too) -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="srm_local_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>srm_shm</transport_id>
        <transport_id>srm_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <!-- Unicast discovery on loopback only (no multicast locator is created when this
             list is set): what rmw's LOCALHOST range does, without its extra UDP transport
             that binds every interface. The launcher sets ROS_AUTOMATIC_DISCOVERY_RANGE to
             SYSTEM_DEFAULT so that rmw keeps this configuration. -->
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <!-- Start-up of the graph (issue 9): announce every 50 ms during the first second and every
             0.5 s afterwards (Fast DDS default: 5 x 100 ms, then 3 s), so that a node started a
             little later than the others is discovered in a fraction of a second, not at the
             next 3 s announcement; the replay's start-up barrier waits for exactly that. -->
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="srm_replay_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
