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
    # Simulation and interfaces (the node's defaults; `ros2 param describe` explains each).
    # Physics: semi-implicit Euler at physics_rate; the position and trajectory controllers
    # are a PD loop with gravity feed-forward, critically damped at 25 rad/s on every joint.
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
