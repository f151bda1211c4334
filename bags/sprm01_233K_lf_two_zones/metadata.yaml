rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2057300000
  starting_time:
    nanoseconds_since_epoch: 1715688000000000000
  message_count: 413
  topics_with_message_count:
  - topic_metadata:
      name: /stand/pressure/block
      type: srm_interfaces/msg/SampleBlock
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_12877f0532babb36af65000681e6f673996c00a192d2959f864a8a728d3672b3
    message_count: 206
  - topic_metadata:
      name: /stand/thrust/block
      type: srm_interfaces/msg/SampleBlock
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_12877f0532babb36af65000681e6f673996c00a192d2959f864a8a728d3672b3
    message_count: 206
  - topic_metadata:
      name: /stand/firing
      type: srm_interfaces/msg/FiringInfo
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_4a8aa9153bbc52fbb2ca8b8d0599ef15ea739a22aeacf2756f6caabc7ab2f414
    message_count: 1
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - sprm01_233K_lf_two_zones.mcap
  files:
  - path: sprm01_233K_lf_two_zones.mcap
    starting_time:
      nanoseconds_since_epoch: 1715688000000000000
    duration:
      nanoseconds: 2057300000
    message_count: 413
  custom_data:
    srm_stand.chunk_compression: none
  ros_distro: jazzy
