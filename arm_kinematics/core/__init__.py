"""The pure core: configuration, names, kinematics, joint-state parsing, URDF. No ROS import."""
