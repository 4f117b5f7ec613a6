# arm_kinematics_interfaces/action/RunExperiments goal: the arm moves, clear its workspace.
# On a ROS 2 install (--feedback prints the phase and the progress as it goes):
#   ros2 action send_goal --feedback /sysid/run_experiments arm_kinematics_interfaces/action/RunExperiments "$(cat run_experiments_goal.yaml)"
# Here: arm-kinematics sysid run --excitation sends it; make demo runs one against the mock.
joints: []             # every joint
excitation: true       # also a Fourier excitation, fitted by least squares
record_path: ''        # '' = keep no recording; else a new rosbag2 (mcap) path
