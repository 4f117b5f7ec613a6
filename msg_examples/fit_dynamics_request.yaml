# arm_kinematics_interfaces/srv/FitDynamics request: identify the joints from the packaged log.
# On a ROS 2 install (log_path: absolute, or package://<package>/<path> in its share/):
#   ros2 service call /sysid/fit arm_kinematics_interfaces/srv/FitDynamics "$(cat fit_dynamics_request.yaml)"
# Here: arm-kinematics sysid fit msg_examples/mock_log
log_path: package://arm_kinematics/msg_examples/mock_log   # rosbag2 or CSV; '' = the live window
method: ls                        # least squares ('experiments': the derivation's method)
topic: ''                         # joint-state topic in the bag; '' = /joint_states
coulomb: false                    # also fit Coulomb friction
robust: false                     # Huber weighting against outliers
