"""Motion planning for the arm: collision checks, PTP and LIN trajectories (no ROS)."""
