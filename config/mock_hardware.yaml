# The mock arm's true dynamics and simulation settings (ROS parameter file of mock_hardware).
#
# dynamics.model picks the plant:
#   rigid_body (default): the arm as linked rigid bodies (Pinocchio), from dynamics.inertial.*
#     and dynamics.joint_dynamics.* below (same names and meaning as the nominal arm's
#     inertial.* and joint_dynamics.* in config/arm.yaml; by default the same values, so the
#     mock is the nominal arm; change them here for a truth that differs from it):
#       (M(q) + armature) qdd + C(q, qd) qd + g(q) + B qd + Fc sign(qd) = tau
#   per_joint: doc/derivation.md's model, each joint alone, from dynamics.{inertia, damping,
#     gravity_cos, gravity_sin, coulomb} below (unused by rigid_body):
#       tau = I*qdd + B*qd + G(q) + Fc*sign(qd),   G(q) = gc*cos(q) + gs*sin(q)
#     G is the torque that holds the joint still. Under the chain's axes a positive shoulder,
#     elbow or wrist pitch angle tips its link down, so gravity pulls towards positive q and
#     the holding torque of a level link is negative: gc < 0 (the shoulder: -0.882 N m at its
#     horizontal hold pose q = 0; doc/derivation.md reports its magnitude, 0.882).
#
# Both plants give doc/derivation.md's shoulder figures at its hold pose (every joint at 0, the
# shoulder moving alone, the others held still): |G| = 0.882 N m, B = 0.08 (per_joint) /
# 0.079994 (rigid_body) N m s/rad, I = 0.052 (per_joint) / M_11 + armature = 0.052051
# (rigid_body) kg m^2. The per_joint values of the other joints are rough point-mass estimates
# for an arm of this size (links 0.2 m); the base yaw turns about the vertical and the wrist
# roll about the tool axis, so gravity does not load them.
mock_hardware:
  ros__parameters:
    dynamics:
      model: rigid_body           # the plant: rigid_body or per_joint
      # per_joint plant, per joint in joint_names order:
      inertia: [0.030, 0.052, 0.020, 0.004, 0.001]       # I [kg m^2]
      damping: [0.050, 0.080, 0.040, 0.010, 0.005]       # B [N m s/rad]
      gravity_cos: [0.0, -0.882, -0.350, -0.050, 0.0]    # gc [N m] (holding torque at q = 0)
      gravity_sin: [0.0, 0.0, 0.0, 0.0, 0.0]             # gs [N m]
      coulomb: [0.0, 0.0, 0.0, 0.0, 0.0]                 # Fc [N m]
      # rigid_body plant: per moving link (base_yaw_link, shoulder_link, elbow_link,
      # wrist_pitch_link, wrist_roll_link), COM in the link frame, inertia about the COM.
      inertial:
        #      base_yaw  shoulder      elbow   wrist_pitch  wrist_roll
        mass:  [0.30,    0.25,         0.10,   0.05,        0.03]     # [kg]
        com_x: [0.0,     0.0916330275, 0.10,   0.04,        0.02]     # centre of mass, x [m]
        com_y: [0.0,     0.0,          0.01,   0.01,        0.0]      # ... y [m]
        com_z: [-0.02,   0.0,          0.0,    0.015,       0.0]      # ... z [m]
        ixx:   [1.6e-4,  5.0e-5,       2.0e-5, 1.0e-5,      8.0e-6]   # inertia [kg m^2]
        ixy:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
        ixz:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
        iyy:   [1.6e-4,  1.0e-3,       3.5e-4, 3.0e-5,      8.0e-6]   # [kg m^2]
        iyz:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
        izz:   [2.4e-4,  1.0e-3,       3.5e-4, 3.0e-5,      8.0e-6]   # [kg m^2]
      joint_dynamics:
        armature: [0.0223455971, 0.0223455971, 0.012, 0.003, 0.001]   # rotor, reflected [kg m^2]
        damping: [0.05, 0.079994, 0.04, 0.01, 0.005]   # viscous friction B [N m s/rad]
        friction: [0.0, 0.0, 0.0, 0.0, 0.0]            # Coulomb friction Fc [N m]
    # Simulation and interfaces (the node's defaults; `ros2 param describe` explains each).
    # Physics: semi-implicit Euler at physics_rate; the position and trajectory controllers
    # are computed-torque control from the plant's own model (inverse dynamics, gravity and
    # friction feed-forward), every joint's error critically damped at 25 rad/s.
    physics_rate: 1000.0          # physics steps per second of simulated time [Hz]
    publish_rate: 100.0           # joint_states per second of simulated time [Hz]
    seed: 0                       # seed of the noise and fault generators
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0]   # held under position control at start [rad]
    real_time_factor: 1.0         # with use_sim_time only; 0 or .inf: as fast as possible
    noise_position: 0.0           # std dev of the noise on published positions [rad]
    noise_velocity: 0.0           # ... velocities [rad/s]
    noise_effort: 0.0             # ... efforts [N m]
    # Fault injection, off by default.
    fault_drop_fraction: 0.0      # share of joint_states dropped at random, 0..1
    fault_freeze: false           # no joint_states while true
    fault_freeze_duration: 0.0    # setting it > 0 stops joint_states for that long [s]
    fault_latency: 0.0            # each joint_state published this long after its stamp [s]
    # The joints forward_effort_controller/commands drives (ros2_control: the controller's
    # joints), its values in this order; [all]: every joint. The others keep their command.
    effort_joints: [all]
