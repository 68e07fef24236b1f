rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 4001700000
  files:
  - duration:
      nanoseconds: 4001700000
    message_count: 1724
    path: demo.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000000300000
  message_count: 1724
  relative_file_paths:
  - demo.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000000300000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 120
    topic_metadata:
      name: /interfacea/link2/image/compressed
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/CompressedImage
      type_description_hash: 
        RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a
  - message_count: 401
    topic_metadata:
      name: /current_pose
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 1203
    topic_metadata:
      name: /pacmod/can_rx
      offered_qos_profiles: []
      serialization_format: cdr
      type: can_msgs/msg/Frame
      type_description_hash: 
        RIHS01_0cdc7d15657573ee6ff151e5cc1943888301e370d957e2c077a154f4755fd976
  version: 9
