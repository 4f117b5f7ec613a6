"""The pure core: configuration, names, kinematics, joint states, inertials, URDF (no ROS)."""
