<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS settings for sled_ros (used unless FASTDDS_DEFAULT_PROFILES_FILE is set).
     docs/flow-control.md says why each one is here. -->
<dds xmlns="http://www.eprosima.com">
  <!-- No intraprocess delivery: readers in the writer's process take the transport path too.
       On the intraprocess path a sample that a full KEEP_ALL reader refuses is never offered
       again, so the writer waits for its acknowledgement forever (the time_scale-0 stall of
       issue 9). On the transport path the refused sample is repaired, as DDS reliability
       promises, once the reader has room: a slow reader slows the writer down, nothing more. -->
  <library_settings>
    <intraprocess_delivery>OFF</intraprocess_delivery>
  </library_settings>
  <profiles>
    <!-- The loopback interface only: used when discovery is LOCALHOST (sled_ros/ros_env.py puts
         this transport in the participant at the marker below); docs/flow-control.md. -->
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>sled_ros_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <!-- A participant that is gone without saying so (a SIGKILLed subscriber) is dropped when
         its lease runs out, and only then is its reader no longer waited for: 5 s instead of
         the default 20 s, so that a killed subscriber holds a time_scale-0 run for at most
         about 5 s, less than the simulator's stall_s (10 s). Announced every 0.1 s instead of
         every 3 s: a new process whose first announcements went unanswered is found at the next
         one, so that it matches the subscribers already running within a fraction of a second
         (bench/discovery.py), the bound the nodes' start waits on (docs/nodes.md, "Start order"). -->
    <participant profile_name="sled_ros_participant" is_default_profile="true">
      <rtps>
        <!-- sled_ros: loopback transports -->
        <builtin>
          <discovery_config>
            <leaseDuration><sec>5</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <!-- A reliable writer repairs lost or refused samples when the reader answers its
         heartbeat; with the default 3-s period a refused sample waits seconds. 5 ms keeps
         repair and acknowledgement (wait_for_all_acked) prompt. ROS QoS settings still apply. -->
    <data_writer profile_name="sled_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>5000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
