# The arm: the one place for its geometry, joint names and joint limits (ROS parameter file).
# Every node of arm_kinematics loads this file; the pure core reads the same keys
# (arm_kinematics.config.ArmConfig.from_yaml). Units: metres and radians. Frame: base_link.
#
# Chain (from the derivation in the package's README):
#   T = Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4)
/**:
  ros__parameters:
    joint_names: [base_yaw, shoulder, elbow, wrist_pitch, wrist_roll]
    geometry:
      l0: 0.10   # base plate to shoulder axis, along z [m]
      l1: 0.20   # upper arm, shoulder to elbow [m]
      l2: 0.20   # forearm, elbow to wrist pitch axis [m]
      l3: 0.08   # wrist pitch axis to tool point, along the tool axis [m]
      d1: 0.02   # lateral offset at the elbow and again at the wrist, along y [m]
      d2: 0.03   # tool point offset normal to the tool axis, along z [m]
    joint_limits:
      # Position limits per joint, in joint_names order [rad]. The derivation gives none:
      # these allow a full turn on every joint; narrow them to your arm.
      lower: [-3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793]
      upper: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
      # Speed [rad/s] and torque [N·m] limits per joint, for the URDF and the mock arm's motors.
      velocity: [3.0, 3.0, 3.0, 4.0, 6.0]
      effort: [10.0, 10.0, 6.0, 3.0, 1.0]
