# arm_kinematics_interfaces/srv/SolveIK request: tool straight down over a point in front.
# On a ROS 2 install:
#   ros2 service call /solve_ik arm_kinematics_interfaces/srv/SolveIK "$(cat solve_ik_request.yaml)"
# Here: arm-kinematics call-ik 0.25 0.05 0.05
target: {x: 0.25, y: 0.05, z: 0.05}   # [m] in base_link
pitch: 1.5707963267948966             # [rad] shoulder + elbow + wrist_pitch; pi/2 = tool down
roll: 0.0                             # [rad] wrist_roll
seed: {name: [], position: []}        # none: the elbow-up branch facing the target
all_solutions: false                  # true: every branch in alternatives too
# The answer: success, error_code, message, then joint_names and positions [rad] (same order).
