"""mock_hardware over real DDS: joint states, commands, sim time, bad input, faults, processes."""

import copy
import math

from arm_kinematics.core.config import ConfigError, default_config, load_parameter_file
from arm_kinematics.core.names import (
    CLOCK_TOPIC, EFFORT_COMMAND_TOPIC, NS_PER_S, POSITION_COMMAND_TOPIC, TRAJECTORY_TOPIC)
from arm_kinematics.dynamics.per_joint import ArmDynamics, default_dynamics_path, load_dynamics
from arm_kinematics.dynamics.rigid_body import load_true_inertials, RigidBodyArm
from arm_kinematics.dynamics.simulation import ControlMode, Trajectory
from arm_kinematics.nodes.mock_hardware import (
    CLOCK_QOS, MockHardware, PARAMETERS)
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
from arm_kinematics.ros.mock_truth import read_truth
from arm_kinematics.ros.session import RosSession
from builtin_interfaces.msg import Duration, Time
import numpy as np
import pytest
from rcl_interfaces.msg import Log, Parameter as ParameterMessage, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from ros_harness import DEADLINE_S
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
NAMES = list(ARM.joint_names)
DYNAMICS = load_dynamics()            # the per_joint plant's truth
INERTIALS = load_true_inertials()     # the rigid_body plant's (the default)
RIGID = RigidBodyArm(ARM, INERTIALS)
GC, GS = np.array(DYNAMICS.gravity_cos), np.array(DYNAMICS.gravity_sin)
SETTLED_RAD = 1e-3
HOLD = [0.1, 0.2, 0.3, 0.4, 0.5]
FREE_JOINTS = {'joint_limits.lower': [-1e3] * 5, 'joint_limits.upper': [1e3] * 5}


def mock(ros, sim_time=True, **parameters):
    """Start mock_hardware in the harness; sim time as fast as possible unless told otherwise."""
    if sim_time:
        parameters = {'use_sim_time': True, 'real_time_factor': 0.0, **parameters}
    return ros.add_node(MockHardware, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def stamp_ns(message):
    return message.header.stamp.sec * NS_PER_S + message.header.stamp.nanosec


def gravity(q, model='rigid_body'):
    """Return the torque that holds the arm still at q [N m], by the plant's own model."""
    return RIGID.gravity(q) if model == 'rigid_body' else GC * np.cos(q) + GS * np.sin(q)


def reached(states, target, tolerance=SETTLED_RAD):
    """Return a predicate: the latest joint state is within tolerance of target [rad]."""
    return lambda: bool(states) and np.max(np.abs(np.subtract(states[-1].position,
                                                              target))) < tolerance


def until_stamp(states, seconds):
    """Return a predicate: a joint state stamped at or after ``seconds`` [s] has arrived."""
    return lambda: bool(states) and stamp_ns(states[-1]) >= seconds * NS_PER_S


def test_real_time_joint_states_hold_the_initial_pose_with_gravity_torque(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    node = mock(ros, sim_time=False, initial_positions=HOLD)
    assert ros.spin_until(lambda: len(states) >= 30)
    start_ns = node.origin_ns
    for message in states:
        assert list(message.name) == NAMES
        assert list(message.position) == HOLD
        assert list(message.velocity) == [0.0] * 5
        np.testing.assert_allclose(message.effort, gravity(np.array(HOLD)), atol=1e-12)
        assert (stamp_ns(message) - start_ns) % (NS_PER_S // 100) == 0  # on the 100 Hz grid
    assert {stamp_ns(b) - stamp_ns(a) for a, b in zip(states, states[1:])} == {NS_PER_S // 100}
    assert stamp_ns(states[0]) > 1_000_000_000 * NS_PER_S           # ROS (system) time


def test_joint_states_are_best_effort_unless_overridden_to_reliable(ros):
    assert JOINT_STATE_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    shared = copy.copy(JOINT_STATE_QOS)
    mock(ros, sim_time=False)
    node = ros.add_node(MockHardware, namespace='reliable', parameter_overrides=[
        Parameter('qos_overrides./reliable/joint_states.publisher.reliability',
                  value='reliable')])
    assert node.state_publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE

    def offered(topic):
        return [i.qos_profile.reliability for i in ros.node.get_publishers_info_by_topic(topic)]

    assert ros.spin_until(lambda: offered('/joint_states') and offered('/reliable/joint_states'))
    assert offered('/joint_states') == [ReliabilityPolicy.BEST_EFFORT]
    assert offered('/reliable/joint_states') == [ReliabilityPolicy.RELIABLE]
    assert JOINT_STATE_QOS == shared          # the overrides went into the node's own copy


def test_true_dynamics_are_read_only_parameters_and_overridable_at_start(ros):
    node = mock(ros, sim_time=False)
    for name, value in DYNAMICS.to_parameters().items():
        assert node.get_parameter(name).value == value
    result = node.set_parameters([Parameter('dynamics.inertia', value=[1.0] * 5)])[0]
    assert not result.successful
    damping = [0.1, 0.2, 0.3, 0.04, 0.05]
    other = mock(ros, sim_time=False, **{'dynamics.damping': damping})
    assert other.sim.dynamics.damping == tuple(damping)


@pytest.mark.parametrize('name, value, words', [
    ('noise_position', -0.1, 'out of range'),      # the descriptor's range (rclpy)
    ('fault_latency', math.inf, 'out of range'),
    ('fault_drop_fraction', 1.5, 'out of range'),
    ('real_time_factor', math.nan, '>= 0'),
    ('use_sim_time', True, 'start-up'),
])
def test_parameters_are_validated(ros, name, value, words):
    node = mock(ros, sim_time=False)
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and words in result.reason
    assert node.set_parameters([Parameter('noise_effort', value=0.5)])[0].successful
    assert node.sim.noise.effort == 0.5


def test_a_position_command_settles_in_sim_time_with_clock(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    clocks = ros.collect(Clock, CLOCK_TOPIC, CLOCK_QOS)
    mock(ros)
    commands = ros.node.create_publisher(Float64MultiArray, POSITION_COMMAND_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(commands)
    target = [1.0, -0.5, 1.2, -0.3, 2.0]
    commands.publish(Float64MultiArray(data=target))
    assert ros.spin_until(reached(states, target))
    settled = stamp_ns(states[-1])
    assert ros.spin_until(until_stamp(states, settled / NS_PER_S + 1.0))
    assert all(np.max(np.abs(np.subtract(m.position, target))) < SETTLED_RAD
               for m in states if stamp_ns(m) >= settled)
    assert settled < 100 * NS_PER_S                                  # simulated time from 0
    clock_ns = {c.clock.sec * NS_PER_S + c.clock.nanosec for c in clocks}
    assert len(clock_ns) > 10 and max(clock_ns) <= stamp_ns(states[-1]) + NS_PER_S
    assert all(t % (NS_PER_S // 100) == 0 for t in clock_ns)        # the samples' times


def test_an_effort_command_reaches_the_terminal_velocity_per_joint_plant(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    mock(ros, **FREE_JOINTS, **{'dynamics.model': 'per_joint'})
    commands = ros.node.create_publisher(Float64MultiArray, EFFORT_COMMAND_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(commands)
    tau = gravity(np.zeros(5), 'per_joint') + [0.1, 0.0, 0.0, 0.0, -0.02]
    commands.publish(Float64MultiArray(data=tau.tolist()))
    damping = np.array(DYNAMICS.damping)
    terminal = [0.1 / damping[0], -0.02 / damping[4]]
    assert ros.spin_until(lambda: bool(states) and np.allclose(
        np.array(states[-1].velocity)[[0, 4]], terminal, rtol=1e-6, atol=0))
    last = states[-1]
    assert list(last.effort) == tau.tolist()
    assert list(last.position)[1:4] == [0.0, 0.0, 0.0]             # held by their gravity torque


def test_effort_on_some_joints_while_the_others_are_held_rigid_body(ros):
    """effort_joints: base yaw and wrist roll under effort, the rest held by position control."""
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    node = mock(ros, **FREE_JOINTS, effort_joints=['wrist_roll', 'base_yaw'])
    commands = ros.node.create_publisher(Float64MultiArray, EFFORT_COMMAND_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(commands)
    commands.publish(Float64MultiArray(data=[-0.02, 0.1]))       # in effort_joints' order
    damping = np.array(INERTIALS.damping)
    terminal = [0.1 / damping[0], -0.02 / damping[4]]
    assert ros.spin_until(lambda: bool(states) and np.allclose(
        np.array(states[-1].velocity)[[0, 4]], terminal, rtol=1e-6, atol=0))
    last = states[-1]
    assert last.effort[0] == 0.1 and last.effort[4] == -0.02
    np.testing.assert_allclose(last.position[1:4], [0.0, 0.0, 0.0], atol=1e-6)   # held
    assert node.sim.modes[1:4] == (ControlMode.POSITION,) * 3
    result = node.set_parameters([Parameter('effort_joints', value=['elbow', 'nose'])])[0]
    assert not result.successful and 'effort_joints' in result.reason


def trajectory_message(start_ns, points, names=NAMES):
    message = JointTrajectory(joint_names=list(names))
    message.header.stamp = Time(sec=start_ns // NS_PER_S, nanosec=start_ns % NS_PER_S)
    for t, positions, velocities in points:
        message.points.append(JointTrajectoryPoint(
            positions=list(positions), velocities=list(velocities),
            time_from_start=Duration(sec=int(t), nanosec=round((t % 1) * NS_PER_S))))
    return message


def test_a_stamped_trajectory_is_followed_by_name_in_sim_time(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    mock(ros, real_time_factor=5.0)
    trajectories = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(trajectories)
    assert ros.spin_until(lambda: bool(states))
    start_ns = stamp_ns(states[-1]) + 3 * NS_PER_S    # 0.6 s of wall time to get there first
    times = [0.0, 1.0, 2.0]
    positions = np.array([[0.0] * 5, [0.5, -0.4, 0.8, 0.3, -1.0], [1.0, 0.2, 0.4, -0.2, 0.5]])
    velocities = np.array([[0.0] * 5, [0.6, 0.1, -0.3, -0.4, 1.2], [0.0] * 5])
    order = [4, 2, 0, 3, 1]
    trajectories.publish(trajectory_message(start_ns, [
        (t, p[order], v[order]) for t, p, v in zip(times, positions, velocities)],
        names=[NAMES[i] for i in order]))
    assert ros.spin_until(until_stamp(states, start_ns / NS_PER_S + 3.0))
    path = Trajectory(start_ns / NS_PER_S + np.array(times), positions, velocities)
    followed = [m for m in states if stamp_ns(m) >= start_ns - NS_PER_S]
    assert len(followed) > 300
    for message in followed:
        expected = path.sample(stamp_ns(message) / NS_PER_S)[0]
        np.testing.assert_allclose(message.position, expected, atol=2e-3)
    np.testing.assert_allclose(states[-1].position, positions[-1], atol=SETTLED_RAD)


def test_a_trajectory_arriving_after_its_start_is_joined_with_a_warning(ros):
    """Warned about when joined in progress with a jump of the reference, not otherwise."""
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    logs = ros.collect(Log, '/rosout', 100)
    node = mock(ros, real_time_factor=1.0)
    trajectories = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(trajectories)
    assert ros.spin_until(lambda: bool(states))

    def late_warnings():
        return [log.msg for log in logs if log.name == MockHardware.NODE_NAME
                and log.level == Log.WARN and 'joined in progress' in log.msg]

    now_ns, here = stamp_ns(states[-1]), list(states[-1].position)
    trajectories.publish(trajectory_message(now_ns + NS_PER_S, [(1.0, here, [])]))  # on time
    trajectories.publish(trajectory_message(    # late, but its first second holds the pose
        now_ns - NS_PER_S // 10, [(0.0, here, []), (1.0, here, []), (5.0, [0.2] * 5, [])]))
    late_start_ns = now_ns + NS_PER_S // 2
    late = trajectory_message(   # late into a move: the reference jumps
        late_start_ns, [(0.0, here, []), (0.2, [0.1] * 5, []), (5.0, [0.2] * 5, [])])
    # The second, on time, has taken over; the late one will be 0.7 s into its move.
    assert ros.spin_until(lambda: stamp_ns(states[-1]) >= now_ns + 12 * NS_PER_S // 10)
    trajectories.publish(late)
    assert ros.spin_until(lambda: late_warnings()), 'no warning for the late trajectory'
    # A refused trajectory after it, by the same publisher: its warning comes after any other
    # of the three would have (one subscription, one logger), so by then all are in.
    trajectories.publish(trajectory_message(now_ns, []))
    assert ros.spin_until(lambda: any('trajectory: no points' in log.msg for log in logs))
    (warning,) = late_warnings()                            # the first two were not warned of
    arrived_after = float(warning.split('arrived ')[1].split(' s')[0])
    late_by_now = node.sim.time - late_start_ns / NS_PER_S   # the mock's clock, in this process
    assert 0.7 <= arrived_after <= late_by_now


def test_the_installed_mock_takes_a_real_time_factor_set_at_run_time(ros):
    """
    Set at run time (its timer on the EventsExecutor), the factor is taken and the stream goes on.

    How fast sim time then runs against the wall clock (1x, then 4x) is a figure of make bench
    (bench/pace_bench.py), not an assert: load on the machine moves it.
    """
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    node = Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p', 'real_time_factor:=1.0')
    client = ros.node.create_client(SetParameters, '/mock_hardware/set_parameters')
    try:
        assert ros.spin_until(lambda: bool(states)), 'no joint_states from the installed mock'
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=4.0)
        answer = ros.call(client, SetParameters.Request(
            parameters=[ParameterMessage(name='real_time_factor', value=value)]))
        assert answer.results[0].successful
        assert ros.get_parameters('/mock_hardware', ['real_time_factor']) == {
            'real_time_factor': 4.0}
        changed = stamp_ns(states[-1])
        assert ros.spin_until(lambda: stamp_ns(states[-1]) > changed + NS_PER_S)  # it goes on
    finally:
        code, err = node.stop(), node.stderr()
    assert code == 0 and 'Traceback' not in err, err


BAD = [
    (POSITION_COMMAND_TOPIC, Float64MultiArray(data=[0.0] * 4), '4 values, expected 5'),
    (POSITION_COMMAND_TOPIC, Float64MultiArray(data=[0.0, math.nan, 0.0, 0.0, 0.0]),
     'not finite'),
    (POSITION_COMMAND_TOPIC, Float64MultiArray(data=[0.0, 0.0, 4.0, 0.0, 0.0]),
     'elbow 4 outside the position limits'),
    (EFFORT_COMMAND_TOPIC, Float64MultiArray(data=[0.0] * 6), '6 values, expected 5'),
    (EFFORT_COMMAND_TOPIC, Float64MultiArray(data=[math.inf, 0.0, 0.0, 0.0, 0.0]),
     'not finite'),
    (EFFORT_COMMAND_TOPIC, Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0, 1.5]),
     'wrist_roll 1.5 beyond the effort limits'),
    (TRAJECTORY_TOPIC, trajectory_message(0, [(1.0, [0.0] * 5, [])],
                                          names=NAMES[:4] + ['gripper']),
     'unknown joint(s) gripper'),
    (TRAJECTORY_TOPIC, trajectory_message(0, [(1.0, [0.0] * 5, []), (0.5, [0.0] * 5, [])]),
     'strictly increasing'),
    (TRAJECTORY_TOPIC, trajectory_message(0, [(1.0, [0.0, 9.0, 0.0, 0.0, 0.0], [])]),
     'shoulder 9 outside the position limits'),
]


def test_bad_commands_are_refused_with_a_warning_and_change_nothing(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    logs = ros.collect(Log, '/rosout', 100)
    node = mock(ros, sim_time=False, initial_positions=HOLD)
    publishers = {topic: ros.node.create_publisher(type(message), topic, COMMAND_QOS)
                  for topic, message, _ in BAD}
    for publisher in publishers.values():
        ros.wait_for_subscribers(publisher)

    def warnings(topic, words):
        return [log for log in logs if log.name == MockHardware.NODE_NAME
                and log.level == Log.WARN and log.msg.startswith(topic) and words in log.msg]

    first, after = BAD[0], BAD[1]
    assert first[0] == after[0]          # one topic: one publisher, one subscription, in order
    for index, (topic, message, words) in enumerate(BAD):
        publishers[topic].publish(message)
        assert ros.spin_until(lambda: warnings(topic, words)), f'no warning "{words}" on {topic}'
        if index == 0:
            publishers[topic].publish(message)       # the same problem again: throttled
    # BAD[1] went after the repeat: its warning came, so the repeat was taken, and not warned of.
    assert len(warnings(first[0], first[2])) == 1
    assert states and all(list(m.position) == HOLD for m in states)
    assert node.sim.target.tolist() == HOLD
    publishers[POSITION_COMMAND_TOPIC].publish(Float64MultiArray(data=[0.0] * 5))
    assert ros.spin_until(reached(states, [0.0] * 5)), 'the node stopped obeying'


def record_run(seed, seconds=3.0):
    """Run a noisy mock in its own context; return {stamp [ns]: (position, velocity, effort)}."""
    ros = RosSession('test_probe')
    try:
        states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
        mock(ros, seed=seed, initial_positions=HOLD, noise_position=1e-3, noise_velocity=1e-2,
             noise_effort=0.05)
        assert ros.spin_until(until_stamp(states, seconds))
        return {stamp_ns(m): (tuple(m.position), tuple(m.velocity), tuple(m.effort))
                for m in states}
    finally:
        ros.close()


def test_two_runs_with_the_same_seed_publish_identical_joint_states():
    first, second, other = record_run(seed=5), record_run(seed=5), record_run(seed=6)
    common = first.keys() & second.keys()
    assert len(common) > 250                         # 300 published; discovery may miss a few
    assert all(first[t] == second[t] for t in common)
    different = first.keys() & other.keys()
    assert len(different) > 250                      # the same stamps, other values
    assert all(first[t] != other[t] for t in different)


def test_dropped_frozen_and_resumed_joint_states(ros):
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    clocks = ros.collect(Clock, CLOCK_TOPIC, CLOCK_QOS)
    node = mock(ros, fault_drop_fraction=0.5)
    assert ros.spin_until(until_stamp(states, 4.0))
    span = (stamp_ns(states[-1]) - stamp_ns(states[0])) / (NS_PER_S // 100)
    assert 0.35 * span < len(states) < 0.65 * span

    node.set_parameters([Parameter('fault_drop_fraction', value=0.0),
                         Parameter('fault_freeze', value=True)])
    frozen_at = node.sim.time
    assert ros.spin_until(lambda: clocks and clocks[-1].clock.sec >= frozen_at + 1.0)
    assert stamp_ns(states[-1]) <= (frozen_at + 0.01) * NS_PER_S      # the clock went on
    node.set_parameters([Parameter('fault_freeze', value=False)])
    assert ros.spin_until(until_stamp(states, frozen_at + 1.5))

    node.set_parameters([Parameter('fault_freeze_duration', value=0.5)])
    frozen_at = node.sim.time
    assert ros.spin_until(until_stamp(states, frozen_at + 1.0))
    after = [stamp_ns(m) / NS_PER_S for m in states if stamp_ns(m) > frozen_at * NS_PER_S]
    assert after[0] == pytest.approx(frozen_at + 0.5, abs=0.011)
    assert np.allclose(np.diff(after), 0.01)                          # every one after it


def test_injected_latency_holds_each_joint_state_back(ros):
    arrivals = []
    ros.node.create_subscription(
        JointState, 'joint_states',
        lambda m: arrivals.append((ros.node.get_clock().now().nanoseconds, stamp_ns(m))),
        JOINT_STATE_QOS)
    mock(ros, sim_time=False, fault_latency=0.2)
    assert ros.spin_until(lambda: len(arrivals) >= 20)
    held_back_ns = [received - stamp for received, stamp in arrivals]
    assert min(held_back_ns) >= 0.2 * NS_PER_S
    assert {b[1] - a[1] for a, b in zip(arrivals, arrivals[1:])} == {NS_PER_S // 100}


def test_the_packaged_file_holds_the_nodes_defaults():
    packaged = load_parameter_file(default_dynamics_path(), node_key='mock_hardware')
    for name, (default, _, _) in PARAMETERS.items():
        assert packaged[name] == default, name


def test_installed_mock_takes_a_params_file_shows_its_truth_and_stops_cleanly(ros, tmp_path):
    damping = [0.06, 0.09, 0.05, 0.02, 0.006]
    params = tmp_path / 'mock.yaml'
    params.write_text(yaml.safe_dump({'mock_hardware': {'ros__parameters': {
        'dynamics': {'damping': damping}, 'publish_rate': 50.0}}}))
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    node = Child.node('mock_hardware', '--params-file', str(params))
    try:
        truth = read_truth(ros, ARM, timeout=DEADLINE_S).dynamics
        assert truth == ArmDynamics(**{**vars(DYNAMICS), 'damping': tuple(damping)})
        client = ros.node.create_client(GetParameters, '/mock_hardware/get_parameters')
        response = ros.call(client, GetParameters.Request(names=['publish_rate']))
        assert response.values[0].double_value == 50.0
        assert ros.spin_until(lambda: len(states) >= 3)
        assert stamp_ns(states[-1]) - stamp_ns(states[-2]) == NS_PER_S // 50
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 0, err
    assert 'Traceback' not in err


@pytest.mark.parametrize('setting, words', [
    ('initial_positions:=[9.0, 0.0, 0.0, 0.0, 0.0]', 'initial positions: base_yaw 9 outside'),
    ('publish_rate:=2000.0', 'publish_rate must be > 0 and <= physics_rate'),
    ('publish_rate:=50', "type 'INTEGER', expecting type 'DOUBLE'"),
    ('dynamics.inertial.mass:=[0.3, -0.25, 0.1, 0.05, 0.03]', 'mass of shoulder_link must be > 0'),
    ('dynamics.inertial.ixx:=[1.6e-4, 5e-3, 2e-5, 1e-5, 8e-6]', 'shoulder_link'),
    ('dynamics.joint_dynamics.friction:=[0.0, 0.0, -0.1, 0.0, 0.0]',
     'friction of elbow must be >= 0'),
    ('dynamics.model:=springs', 'dynamics.model must be one of rigid-body, per-joint'),
    ('effort_joints:=[nose]', 'effort_joints must be [all] or joints of'),
])
def test_installed_mock_refuses_a_bad_configuration(setting, words):
    node = Child.node('mock_hardware', '-p', setting)
    try:
        node.process.wait(timeout=3 * DEADLINE_S)
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 1
    assert 'mock_hardware: configuration error: ' in err and words in err, err
    assert 'Traceback' not in err


def test_reading_the_truth_of_no_running_mock_is_a_configuration_error(ros):
    with pytest.raises(ConfigError, match='is not running'):
        read_truth(ros, ARM, target='/no_such_mock', timeout=0.5)
