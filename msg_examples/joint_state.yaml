# sensor_msgs/msg/JointState as the arm publishes it (positions [rad], velocities [rad/s],
# efforts [N m]); fk_node answers it with a pose on /ee_pose.
#   ros2 topic pub --once /joint_states sensor_msgs/msg/JointState "$(cat joint_state.yaml)"
name: [base_yaw, shoulder, elbow, wrist_pitch, wrist_roll]
position: [0.3, -0.2, 0.5, 0.1, -0.4]
velocity: [0.0, 0.0, 0.0, 0.0, 0.0]
effort: [0.0, 0.882, 0.35, 0.05, 0.0]
