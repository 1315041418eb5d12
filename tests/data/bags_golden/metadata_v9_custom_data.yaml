rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 0
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 0
  topics_with_message_count:
    []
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
  custom_data:
    operator: alice
  ros_distro: jazzy