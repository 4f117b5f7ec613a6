# The arm: the one place for its geometry, joint names, joint limits and nominal inertials (ROS
# parameter file). Every node of arm_kinematics loads this file; the pure core reads the same
# keys (arm_kinematics.core.config.ArmConfig.from_yaml, and
# arm_kinematics.core.inertials.load_inertials). Units: SI (metres, radians, kilograms).
# Frame: base_link.
#
# Chain (doc/derivation.md §Chain):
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
      # Position limits per joint, in joint_names order [rad]. doc/derivation.md gives none:
      # these allow a full turn on every joint; narrow them to your arm.
      lower: [-3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793, -3.141592653589793]
      upper: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
      # Speed [rad/s] and torque [N·m] limits per joint, for the URDF, the mock arm's motors and
      # the motion planner.
      velocity: [3.0, 3.0, 3.0, 4.0, 6.0]
      effort: [10.0, 10.0, 6.0, 3.0, 1.0]
      # Acceleration limits per joint [rad/s^2], for the motion planner (arm_kinematics.motion).
      # This arm's default: full speed in about 0.3 s; full speed and acceleration on every
      # joint at once need at most a fifth of any joint's effort limit on the nominal model
      # (the shoulder's), which leaves the planner effort headroom for the feedback.
      acceleration: [10.0, 10.0, 10.0, 15.0, 20.0]
      # Jerk limits per joint [rad/s^3], optional: left out (or []), jerk is unlimited and the
      # planned accelerations step. For example:
      # jerk: [100.0, 100.0, 100.0, 150.0, 200.0]
    # Nominal inertials (the URDF's <inertial> and <dynamics>, the rigid-body model). One value
    # per moving link, in joint_names order: base_yaw_link, shoulder_link, elbow_link,
    # wrist_pitch_link, wrist_roll_link (the link each joint turns). The COM is in the link's
    # frame (its joint's frame: x along the link at q = 0, as in the chain above); the inertia
    # is about the COM in axes parallel to that frame.
    #
    # Chosen so that doc/derivation.md's shoulder protocol (shoulder horizontal, q = 0, every
    # other joint held still at 0) gives its figures: holding torque g_shoulder = -0.882 N m
    # (9.81 m/s^2 x the 0.0899083 kg m of mass moment beyond the shoulder; negative: a positive
    # shoulder angle tips the arm down, so the motor holds it up with a negative torque),
    # B = 0.079994 N m s/rad and M_11 + armature = 0.052051 kg m^2 (links 0.0297054, rotor
    # 0.0223456). shoulder_link's com_x and the shoulder armature carry the digits that make
    # these exact; the rest are round estimates for an arm of this size: an upper arm with
    # the elbow motor, a forearm with the wrist motor, a small wrist and a light tool flange.
    inertial:
      #      base_yaw  shoulder      elbow   wrist_pitch  wrist_roll
      mass:  [0.30,    0.25,         0.10,   0.05,        0.03]     # [kg]
      com_x: [0.0,     0.0916330275, 0.10,   0.04,        0.02]     # centre of mass, x [m]
      com_y: [0.0,     0.0,          0.01,   0.01,        0.0]      # ... y [m]
      com_z: [-0.02,   0.0,          0.0,    0.015,       0.0]      # ... z [m]
      ixx:   [1.6e-4,  5.0e-5,       2.0e-5, 1.0e-5,      8.0e-6]   # inertia about the COM [kg m^2]
      ixy:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
      ixz:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
      iyy:   [1.6e-4,  1.0e-3,       3.5e-4, 3.0e-5,      8.0e-6]   # [kg m^2]
      iyz:   [0.0,     0.0,          0.0,    0.0,         0.0]      # [kg m^2]
      izz:   [2.4e-4,  1.0e-3,       3.5e-4, 3.0e-5,      8.0e-6]   # [kg m^2]
    joint_dynamics:
      # Rotor inertia reflected through the gearbox (rotor inertia x ratio^2) [kg m^2]; base and
      # shoulder share a motor and gearbox.
      armature: [0.0223455971, 0.0223455971, 0.012, 0.003, 0.001]
      damping: [0.05, 0.079994, 0.04, 0.01, 0.005]   # viscous friction B [N m s/rad]
      # Coulomb friction Fc [N m]. Zero, as in doc/derivation.md's model: with Fc > 0 its
      # constant-velocity experiment measures B + Fc / speed.
      friction: [0.0, 0.0, 0.0, 0.0, 0.0]
    # Collision bodies (arm_kinematics.core.collision_geometry; the URDF's <collision>, the
    # planner's collision model): each a capsule, the segment from its link's origin to the next
    # joint's (the tool point for the wrist pitch link), swept by a radius [m].
    collision:
      base_radius: 0.035   # base_link's column, base plate (z = 0) to the shoulder axis [m]
      # One per moving link, in joint_names order (base_yaw_link ... wrist_roll_link); 0: no
      # shape (the base yaw link has no length, the tool flange sits inside the wrist's cap).
      link_radius: [0.0, 0.025, 0.02, 0.015, 0.0]
      # Pairs that touch in every configuration, never checked (an SRDF's disable_collisions):
      # the column carries the shoulder and stands on the ground; neighbouring links meet at
      # their joint.
      disabled_pairs: ['base_link shoulder_link', 'base_link ground',
                       'shoulder_link elbow_link', 'elbow_link wrist_pitch_link']
    # The arm's surroundings: the ground is the half space below ground_z [m] in base_link
    # (default: the base plate's plane). Boxes (a table, a wall) are usually declared in a
    # parameter file of their own, read over this one:
    #   environment:
    #     boxes: [table]
    #     table: {center: [0.35, 0.0, -0.01], size: [0.4, 0.6, 0.02], yaw: 0.0}   # [m], [rad]
    environment:
      ground_z: 0.0
