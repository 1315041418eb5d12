rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1632000000
  starting_time:
    nanoseconds_since_epoch: 12000000
  message_count: 304
  topics_with_message_count:
    - topic_metadata:
        name: /edge_servo/desired_trajectory
        type: trajectory_msgs/msg/JointTrajectory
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
        type_description_hash: RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e
      message_count: 221
    - topic_metadata:
        name: /edge_servo/edge
        type: edge_servo/msg/EdgeObservation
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
        type_description_hash: RIHS01_279fd3aea47a3ef7b2565f589d52e8deec7f794d80b0dd1243b07c064ad2d8de
      message_count: 83
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - sample_expected_0.mcap
  files:
    - path: sample_expected_0.mcap
      starting_time:
        nanoseconds_since_epoch: 12000000
      duration:
        nanoseconds: 1632000000
      message_count: 304
  custom_data: ~
  ros_distro: jazzy