"""
The package's ROS names and time constants, in one place (plain Python, no ROS import).

Topic, service and action names are relative, as the nodes create them: a namespace or a remap
moves them. Logs (rosbag2 files) name topics absolutely; :func:`absolute` gives that form.
"""

# The package's nodes, each also its executable and its module (arm_kinematics.nodes.<name>);
# bringup.NODES lists them.
MOCK_HARDWARE_NODE = 'mock_hardware'
FK_NODE = 'fk_node'
IK_NODE = 'ik_node'
SYSID_NODE = 'sysid_node'
MOTION_NODE = 'motion_node'

# Parameter files, relative to the package's source or share directory: the arm's (every node
# reads it) and the mock arm's true dynamics.
ARM_CONFIG = 'config/arm.yaml'
MOCK_CONFIG = 'config/mock_hardware.yaml'

# Frames (REP-103/105).
BASE_FRAME = 'base_link'
TOOL_FRAME = 'tool0'

# The arm's state, and ros2_control's command topics (forward_command_controller,
# joint_trajectory_controller).
JOINT_STATES_TOPIC = 'joint_states'
POSITION_COMMAND_TOPIC = 'forward_position_controller/commands'
EFFORT_COMMAND_TOPIC = 'forward_effort_controller/commands'
TRAJECTORY_TOPIC = 'joint_trajectory_controller/joint_trajectory'
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'

# fk_node and ik_node.
EE_POSE_TOPIC = 'ee_pose'
# fk_node's URDF of the arm (std_msgs/String, transient local), as robot_state_publisher's.
ROBOT_DESCRIPTION_TOPIC = 'robot_description'
COMPUTE_FK_SERVICE = 'compute_fk'
SOLVE_IK_SERVICE = 'solve_ik'
SOLVE_IK_POSE_SERVICE = 'solve_ik_pose'
CLICKED_POINT_TOPIC = 'clicked_point'

# sysid_node.
SYSID_ESTIMATES_TOPIC = 'sysid/estimates'
SYSID_RIGID_BODY_TOPIC = 'sysid/rigid_body_estimates'
SYSID_TORQUE_TOPIC = 'sysid/torque'
SYSID_PHASE_TOPIC = 'sysid/phase'
SYSID_FIT_SERVICE = 'sysid/fit'
SYSID_RUN_ACTION = 'sysid/run_experiments'   # an action (RunExperiments)

# motion_node.
MOVE_TO_ACTION = 'move_to'                   # an action (MoveTo)

# Nanoseconds per second: ROS stamps are (sec, nanosec) pairs.
NS_PER_S = 1_000_000_000


def stamp_ns(stamp) -> int:
    """Return a ROS Time or Duration (``sec``, ``nanosec``) in nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def stamp_seconds(stamp) -> float:
    """Return a ROS Time or Duration (``sec``, ``nanosec``) in seconds [s]."""
    return stamp.sec + stamp.nanosec / NS_PER_S


def absolute(name: str) -> str:
    """Return ``name`` in the root namespace, as a log names its topics (``/joint_states``)."""
    return name if name.startswith('/') else '/' + name
