rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    npts_ros.synthetic: 'true'
    npts_ros.synthetic_measured_topics: /npts/imu,/neonate/imu
    npts_ros.synthetic_note: 'python -m npts_ros synth: /floor/imu a simulated ISO
      8608 class B road at 70 km/h (seed 2026); /npts/imu and /neonate/imu the model
      (paper parameters) plus sensor noise'
  duration:
    nanoseconds: 59997558016
  files:
  - duration:
      nanoseconds: 59997558016
    message_count: 72000
    path: arterial_b70.mcap
    starting_time:
      nanoseconds_since_epoch: 1699999999999970304
  message_count: 72000
  relative_file_paths:
  - arterial_b70.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1699999999999970304
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 24000
    topic_metadata:
      name: /floor/imu
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: best_effort
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 24000
    topic_metadata:
      name: /npts/imu
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: best_effort
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 24000
    topic_metadata:
      name: /neonate/imu
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: best_effort
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  version: 9
