"""Joint torque/state logs: rosbag2 (via the pure-Python rosbags) and CSV. No ROS import."""
