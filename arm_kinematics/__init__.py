"""Kinematics, identification and a mock arm for a 5-joint robot arm (ROS 2 Jazzy)."""
