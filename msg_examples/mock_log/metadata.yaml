# A rosbag2 (mcap) of the mock arm for `arm-kinematics sysid fit msg_examples/mock_log`: 13 s of
# mock_hardware on its per-joint plant (-p dynamics.model:=per_joint; otherwise
# config/mock_hardware.yaml: no noise, joint states at 100 Hz, sim time x 1)
# driven by one 10 s period of the Fourier excitation, recorded with
#   arm-kinematics sysid record msg_examples/mock_log --excite --seconds 13
# Topics: /joint_states, /joint_trajectory_controller/joint_trajectory (the excitation),
# /sysid/phase ('excitation' while it plays) and the unused position/effort command topics.
rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 13000095834
  files:
  - duration:
      nanoseconds: 13000095834
    message_count: 1304
    path: mock_log.mcap
    starting_time:
      nanoseconds_since_epoch: 1797437620756346901
  message_count: 1304
  relative_file_paths:
  - mock_log.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797437620756346901
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1301
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 0
    topic_metadata:
      name: /forward_position_controller/commands
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 0
    topic_metadata:
      name: /forward_effort_controller/commands
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 1
    topic_metadata:
      name: /joint_trajectory_controller/joint_trajectory
      offered_qos_profiles: []
      serialization_format: cdr
      type: trajectory_msgs/msg/JointTrajectory
      type_description_hash: 
        RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e
  - message_count: 2
    topic_metadata:
      name: /sysid/phase
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
