"""Dynamics of the arm and its simulation (the mock arm's physics). No ROS import."""
