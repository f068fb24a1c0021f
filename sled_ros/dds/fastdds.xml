<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for sled_ros (used unless FASTDDS_DEFAULT_PROFILES_FILE is set).
     A reliable writer repairs lost samples when the reader answers its heartbeat; with the
     default 3-s heartbeat period a burst at time_scale 0 stalls for seconds. 5 ms keeps
     repair and acknowledgement (wait_for_all_acked) prompt. ROS QoS settings still apply. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="sled_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>5000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
