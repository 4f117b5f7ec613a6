# arm_kinematics_interfaces/srv/RunExperiments request: the arm moves, clear its workspace.
# On a ROS 2 install:
#   ros2 service call /sysid/run_experiments arm_kinematics_interfaces/srv/RunExperiments "$(cat run_experiments_request.yaml)"
# Here: make demo runs it against the mock.
joints: []             # every joint
excitation: true       # also a Fourier excitation, fitted by least squares
record_path: ''        # '' = keep no recording; else a new rosbag2 (mcap) path
