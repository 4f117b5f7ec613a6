# arm_kinematics_interfaces/srv/ComputeFK request: joints by name, any order [rad].
#   ros2 service call /compute_fk arm_kinematics_interfaces/srv/ComputeFK "$(cat compute_fk_request.yaml)"
joint_names: [base_yaw, shoulder, elbow, wrist_pitch, wrist_roll]
positions: [0.3, -0.2, 0.5, 0.1, -0.4]
