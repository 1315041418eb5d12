version: 9
storage_identifier: mcap
duration:
  nanoseconds: 2500000000
starting_time:
  nanoseconds_since_epoch: 1717000000123456789
message_count: 251
topics_with_message_count:
  - topic_metadata:
      name: /joint_states
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
        - history: unknown
          depth: 0
          reliability: reliable
          durability: volatile
          deadline:
            sec: 9223372036
            nsec: 854775807
          lifespan:
            sec: 9223372036
            nsec: 854775807
          liveliness: automatic
          liveliness_lease_duration:
            sec: 9223372036
            nsec: 854775807
          avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 250
  - topic_metadata:
      name: /tf_static_like
      type: nav_msgs/msg/Path
      serialization_format: cdr
      offered_qos_profiles:
        - history: unknown
          depth: 0
          reliability: reliable
          durability: transient_local
          deadline:
            sec: 9223372036
            nsec: 854775807
          lifespan:
            sec: 9223372036
            nsec: 854775807
          liveliness: automatic
          liveliness_lease_duration:
            sec: 9223372036
            nsec: 854775807
          avoid_ros_namespace_conventions: false
        - history: keep_last
          depth: 10
          reliability: reliable
          durability: volatile
          deadline:
            sec: 0
            nsec: 0
          lifespan:
            sec: 0
            nsec: 0
          liveliness: automatic
          liveliness_lease_duration:
            sec: 0
            nsec: 0
          avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b
    message_count: 1
  - topic_metadata:
      name: /no_pub
      type: std_msgs/msg/Header
      serialization_format: cdr
      offered_qos_profiles:
        []
      type_description_hash: ""
    message_count: 0
compression_format: ""
compression_mode: ""
relative_file_paths:
  - run1_0.mcap
files:
  - path: run1_0.mcap
    starting_time:
      nanoseconds_since_epoch: 1717000000123456789
    duration:
      nanoseconds: 2500000000
    message_count: 251
custom_data: ~
ros_distro: jazzy