rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 27435000000
  files:
  - duration:
      nanoseconds: 27435000000
    message_count: 32954
    path: reference.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 32954
  relative_file_paths:
  - reference.mcap
  ros_distro: kilted
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 5487
    topic_metadata:
      name: /sled/odom
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 5487
    topic_metadata:
      name: /sled/accel
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/AccelStamped
      type_description_hash: 
        RIHS01_ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165
  - message_count: 5487
    topic_metadata:
      name: /sled/slippers
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 5487
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: best_effort
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 1
    topic_metadata:
      name: /sled/config
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 5487
    topic_metadata:
      name: /sled/imu/nose
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 5487
    topic_metadata:
      name: /sled/imu/payload
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 31
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 4294967295
          sec: 2147483647
        depth: 100
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 4294967295
          sec: 2147483647
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 4294967295
          sec: 2147483647
        reliability: reliable
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  version: 9
