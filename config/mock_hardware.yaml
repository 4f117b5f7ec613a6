# The mock arm's true dynamics and simulation settings (ROS parameter file of mock_hardware).
# Per joint, in joint_names order (config/arm.yaml), the derivation's model:
#   tau = I*qdd + B*qd + G(q) + Fc*sign(qd),   G(q) = gc*cos(q) + gs*sin(q)
# The shoulder reproduces the derivation's figures: G = 0.882 N m at its horizontal hold pose
# (q = 0), B = 0.08 N m s/rad, I = 0.052 kg m^2. The other joints are rough point-mass
# estimates for an arm of this size (links 0.2 m, about 0.45 kg beyond the shoulder, 0.3 kg
# beyond the elbow, 0.05 kg beyond the wrist): the base yaw turns about the vertical and the
# wrist roll about the tool axis, so gravity does not load them.
mock_hardware:
  ros__parameters:
    dynamics:
      inertia: [0.030, 0.052, 0.020, 0.004, 0.001]       # I [kg m^2]
      damping: [0.050, 0.080, 0.040, 0.010, 0.005]       # B [N m s/rad]
      gravity_cos: [0.0, 0.882, 0.350, 0.050, 0.0]       # gc [N m]
      gravity_sin: [0.0, 0.0, 0.0, 0.0, 0.0]             # gs [N m]
      coulomb: [0.0, 0.0, 0.0, 0.0, 0.0]                 # Fc [N m]
