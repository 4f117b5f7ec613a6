# arm_kinematics_interfaces/srv/SolvePoseIK request: a pose the arm can take exactly
# (the pose of joints [0.3, -0.2, 0.5, 0.1, -0.4] rad).
#   ros2 service call /solve_ik_pose arm_kinematics_interfaces/srv/SolvePoseIK "$(cat solve_ik_pose_request.yaml)"
target:
  header: {frame_id: base_link}
  pose:
    position: {x: 0.43952604660212247, y: 0.17783140292316846, z: 0.07710818726213886}
    orientation: {x: -0.22161977195908025, y: 0.16342582213351073, z: 0.1825661866813172, w: 0.9438465260927932}
