"""ik_node over real DDS: solutions, error codes, seeds, pose targets, collisions, clicks."""

import math
import os

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import (
    fk_base_to_tool, fk_base_to_tool_batch, fk_position, ik, quaternion_to_matrix, rotation_z)
from arm_kinematics.core.names import (
    JOINT_STATES_TOPIC, MOVE_TO_ACTION, POSITION_COMMAND_TOPIC, TRAJECTORY_TOPIC)
from arm_kinematics.motion.collision import (
    CollisionModel, ik_collision_free, ik_pose_collision_free)
from arm_kinematics.nodes.ik_node import IKNode
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import EXECUTOR_VARIABLE, JOINT_STATE_QOS
from arm_kinematics_interfaces.action import MoveTo
from arm_kinematics_interfaces.srv import SolveIK, SolvePoseIK
from geometry_msgs.msg import Point, PointStamped, PoseStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rclpy.action import ActionServer, GoalResponse
from rclpy.parameter import Parameter
from ros_harness import DEADLINE_S, start_mock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import yaml

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
NAMES = list(ARM.joint_names)
CALLS = 1000                 # sequential calls of the pile-up test (make soak's go on longer)
Response = SolveIK.Response
Result = MoveTo.Result
MODEL = CollisionModel(ARM)   # the packaged collision bodies: ik_node's by default


def request(x, y, z, pitch=math.pi / 2, roll=0.0, seed=None, all_solutions=False):
    message = SolveIK.Request(target=Point(x=float(x), y=float(y), z=float(z)),
                              pitch=float(pitch), roll=float(roll), all_solutions=all_solutions)
    if seed is not None:
        message.seed = seed
    return message


def reachable_targets(count, seed=0):
    q = np.random.default_rng(seed).uniform(-math.pi, math.pi, (count, 5))
    q[:, 3] = math.pi / 2 - q[:, 1] - q[:, 2]
    q[:, 4] = 0.0
    return fk_base_to_tool_batch(q, ARM)[:, :3, 3]


def test_a_thousand_reachable_targets_are_solved_free_or_refused_as_colliding(ros):
    """Random tool-down targets: a free solution when one exists, else COLLISION (about half)."""
    ros.add_node(IKNode)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    refused = 0
    for index, target in enumerate(reachable_targets(1000)):
        every = index % 2 == 1
        response = ros.call(client, request(*target, all_solutions=every))
        expected = ik_collision_free(target, MODEL)
        if not expected.ok:          # ik() has branches, all colliding (mostly under ground)
            assert ik(target, ARM).ok and expected.status == Response.COLLISION
            assert not response.success and response.error_code == Response.COLLISION
            assert response.message == expected.message and ' and ' in response.message
            assert list(response.positions) == [] and list(response.alternatives) == []
            refused += 1
            continue
        assert response.success, response.message
        assert response.error_code == Response.SUCCESS
        assert list(response.joint_names) == NAMES
        np.testing.assert_allclose(fk_position(response.positions, ARM), target,
                                   rtol=0, atol=1e-9)
        assert MODEL.collides(response.positions) is None
        np.testing.assert_allclose(response.positions, expected.best, rtol=0, atol=1e-12)
        if not every:
            assert list(response.alternatives) == []     # only the chosen one unless asked
            continue
        assert list(response.alternatives[0].position) == list(response.positions)
        assert len(response.alternatives) == len(expected.solutions)   # the free ones
        for alternative in response.alternatives:
            np.testing.assert_allclose(fk_position(alternative.position, ARM), target, atol=1e-9)
            assert MODEL.collides(alternative.position) is None
    assert 200 < refused < 800, refused           # both kinds were tried


@pytest.mark.parametrize('service', ['solve_ik', 'solve_ik_pose'])
@pytest.mark.parametrize('target, pitch, pair', [
    ((0.25, 0.0, -0.05), math.pi / 2, 'wrist_pitch_link and ground'),    # below the ground
    ((0.05, 0.0, 0.07), 1.92, 'base_link and wrist_pitch_link'),        # folded into the base
])
def test_a_target_whose_every_branch_collides_is_refused_naming_the_pair(
        ros, service, target, pitch, pair):
    ros.add_node(IKNode)
    assert len(ik(target, ARM, pitch=pitch).solutions) == 4      # the pure ik() has them all
    if service == 'solve_ik':
        client = ros.node.create_client(SolveIK, service)
        response = ros.call(client, request(*target, pitch=pitch, all_solutions=True))
    else:
        pose = fk_base_to_tool(ik(target, ARM, pitch=pitch).best, ARM)
        client = ros.node.create_client(SolvePoseIK, service)
        response = ros.call(client, pose_request(pose))
    assert not response.success
    assert response.error_code == SolveIK.Response.COLLISION == SolvePoseIK.Response.COLLISION
    assert response.message.startswith('every IK solution collides') and pair in response.message
    assert list(response.positions) == []
    assert ros.call(client, request(0.25, 0.0, 0.05) if service == 'solve_ik'
                    else pose_request(fk_base_to_tool(np.zeros(5), ARM))).success


def test_a_target_with_colliding_and_free_branches_gets_a_free_one(ros):
    ros.add_node(IKNode)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    pose_client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    # Near the base: ik()'s first branch (front, elbow up) puts the wrist into the column.
    target = (0.0, -0.05, 0.05)
    every = ik(target, ARM)
    assert 'base_link' in MODEL.collides(every.best).describe()
    answer = ros.call(client, request(*target))
    assert answer.success, answer.message
    np.testing.assert_allclose(fk_position(answer.positions, ARM), target, atol=1e-9)
    assert MODEL.collides(answer.positions) is None
    free = [s.q for s in every.solutions if MODEL.collides(s.q) is None]
    assert any(np.allclose(answer.positions, q, atol=1e-12) for q in free)
    # The same as a pose (tool straight down): both facings tie, the free one is answered.
    pose = ros.call(pose_client, pose_request(fk_base_to_tool(every.best, ARM)))
    assert pose.success, pose.message
    assert pose.orientation_error < 1e-9 and MODEL.collides(pose.positions) is None
    np.testing.assert_allclose(reached_matrix(pose), fk_base_to_tool(every.best, ARM), atol=1e-9)
    # A seed beside a colliding branch (elbow down into the ground): the nearest free branch.
    target = (0.25, 0.05, 0.05)
    down = next(s.q for s in ik(target, ARM).solutions if MODEL.collides(s.q) is not None)
    seeded = ros.call(client, request(*target, seed=JointState(name=NAMES,
                                                               position=down.tolist())))
    assert seeded.success and MODEL.collides(seeded.positions) is None
    np.testing.assert_allclose(seeded.positions, ik_collision_free(target, MODEL, seed=down).best,
                               atol=1e-12)


@pytest.mark.parametrize('message, code, words', [
    (request(1.0, 0.0, 0.1), Response.OUT_OF_REACH, 'out of reach'),
    (request(0.0, 0.01, 0.1), Response.INSIDE_OFFSET_CYLINDER, 'offset cylinder'),
    (request(math.nan, 0.0, 0.1), Response.NOT_FINITE, 'finite'),
    (request(0.25, 0.0, 0.05, pitch=math.inf), Response.NOT_FINITE, 'finite'),
    (request(0.25, 0.0, 0.05, seed=JointState(name=NAMES[:2], position=[0.0, 0.0])),
     Response.INVALID_SEED, 'missing joint'),
    (request(0.25, 0.0, 0.05, seed=JointState(name=NAMES, position=[0.0] * 4)),
     Response.INVALID_SEED, '5 names but 4'),
    (request(0.25, 0.0, 0.05, seed=JointState(name=NAMES, position=[0.0, math.nan, 0, 0, 0])),
     Response.NOT_FINITE, 'not finite'),
])
def test_bad_requests_get_their_error_code_and_the_node_answers_on(ros, message, code, words):
    ros.add_node(IKNode)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    response = ros.call(client, message)
    assert not response.success and response.error_code == code
    assert words in response.message
    assert list(response.positions) == [] and list(response.alternatives) == []
    assert ros.call(client, request(0.25, 0.0, 0.05)).success


def test_joint_limits_error_code(ros):
    narrow = {'joint_limits.lower': [-1.0] * 5, 'joint_limits.upper': [1.0] * 5}
    ros.add_node(IKNode, parameter_overrides=[Parameter(k, value=v) for k, v in narrow.items()])
    client = ros.node.create_client(SolveIK, 'solve_ik')
    response = ros.call(client, request(-0.25, 0.0, 0.05))
    assert response.error_code == Response.JOINT_LIMITS and 'joint limits' in response.message


def test_the_seed_picks_the_nearest_branch(ros):
    ros.add_node(IKNode)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    # High enough above the ground that every branch is free.
    every = ros.call(client, request(0.3, 0.1, 0.2, all_solutions=True)).alternatives
    assert len(every) == 4
    for branch in every:
        seed_q = np.array(branch.position) + 0.05
        seed = JointState(name=NAMES[::-1], position=seed_q[::-1].tolist())   # any order
        answer = ros.call(client, request(0.3, 0.1, 0.2, seed=seed))
        np.testing.assert_allclose(answer.positions, branch.position, atol=1e-12)


def pose_request(matrix, frame='base_link'):
    message = SolvePoseIK.Request()
    message.target = PoseStamped()
    message.target.header.frame_id = frame
    p = message.target.pose.position
    p.x, p.y, p.z = (float(v) for v in matrix[:3, 3])
    o = message.target.pose.orientation
    o.x, o.y, o.z, o.w = matrix_to_quaternion(matrix[:3, :3])
    return message


def matrix_to_quaternion(rotation):
    """(x, y, z, w) of a rotation matrix (Shepperd), independent of the core."""
    trace = np.trace(rotation)
    index = int(np.argmax([trace, *np.diag(rotation)]))
    if index == 0:
        w = math.sqrt(1 + trace) / 2
        return ((rotation[2, 1] - rotation[1, 2]) / (4 * w), (rotation[0, 2] - rotation[2, 0]) / (
            4 * w), (rotation[1, 0] - rotation[0, 1]) / (4 * w), w)
    i = index - 1
    j, k = (i + 1) % 3, (i + 2) % 3
    v = [0.0, 0.0, 0.0]
    v[i] = math.sqrt(1 + 2 * rotation[i, i] - trace) / 2
    v[j] = (rotation[j, i] + rotation[i, j]) / (4 * v[i])
    v[k] = (rotation[k, i] + rotation[i, k]) / (4 * v[i])
    return (v[0], v[1], v[2], (rotation[k, j] - rotation[j, k]) / (4 * v[i]))


def reached_matrix(response):
    p, o = response.reached.pose.position, response.reached.pose.orientation
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix((o.x, o.y, o.z, o.w))
    matrix[:3, 3] = (p.x, p.y, p.z)
    return matrix


def test_reachable_poses_come_back_exactly(ros):
    ros.add_node(IKNode)
    client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    # Collision-free configurations: their pose has a free solution (q itself) to answer.
    configurations = np.random.default_rng(1).uniform(-math.pi, math.pi, (600, 5))
    for q in [q for q in configurations if MODEL.collides(q) is None][:200]:
        target = fk_base_to_tool(q, ARM)
        response = ros.call(client, pose_request(target))
        assert response.success, response.message
        assert response.orientation_error < 1e-12
        np.testing.assert_allclose(fk_base_to_tool(response.positions, ARM), target,
                                   atol=1e-9)
        np.testing.assert_allclose(reached_matrix(response), target, atol=1e-9)


def test_a_pose_tilted_out_of_the_arms_plane_by_alpha_has_error_alpha(ros):
    """Tilting the tool out of the plane costs exactly alpha, and nothing reachable costs less."""
    ros.add_node(IKNode)
    client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    rng = np.random.default_rng(2)
    for _ in range(40):
        q = rng.uniform(-1.0, 1.0, 5)
        reachable = fk_base_to_tool(q, ARM)
        normal = rotation_z(q[0])[:3, 1]                # the arm plane's normal
        axis = np.cross(normal, reachable[:3, 0])       # in the plane, normal to the tool axis
        alpha = rng.uniform(0.01, 0.5) * rng.choice([-1, 1])
        tilt = rotation_about(axis, alpha)
        target = reachable.copy()
        target[:3, :3] = tilt @ reachable[:3, :3]
        response = ros.call(client, pose_request(target))
        if not ik_pose_collision_free(target[:3, 3], target[:3, :3], MODEL).ik.ok:
            assert response.error_code == SolvePoseIK.Response.COLLISION, response.message
            continue     # the nearest orientation's every solution collides
        assert response.success, response.message
        np.testing.assert_allclose(reached_matrix(response)[:3, 3], target[:3, 3], atol=1e-9)
        yaws = {s.q[0] for s in ik(target[:3, 3], ARM).solutions}   # front and back
        least = least_reachable_error(target, yaws)
        assert response.orientation_error <= abs(alpha) + 1e-9
        assert response.orientation_error <= least + 1e-9
        if response.orientation_error > abs(alpha) - 1e-9:
            assert response.orientation_error == pytest.approx(abs(alpha), abs=1e-9)


def rotation_about(axis, angle):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew


def least_reachable_error(target, yaws, steps=721):
    """Brute force: the least angle from target to Rz(yaw) Ry(pitch) Rx(roll) over a grid."""
    pitch, roll = np.meshgrid(*2 * [np.linspace(-math.pi, math.pi, steps)])
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    zero = np.zeros_like(cp)
    pitch_roll = np.array([[cp, sp * sr, sp * cr], [zero, cr, -sr], [-sp, cp * sr, cp * cr]])
    best = math.inf
    for yaw in yaws:
        local = rotation_z(yaw)[:3, :3].T @ target[:3, :3]
        cosine = (np.einsum('ij...,ij->...', pitch_roll, local) - 1) / 2
        best = min(best, float(np.arccos(np.clip(cosine, -1, 1)).min()))
    return best + 2 * math.pi / (steps - 1)   # the grid's spacing bounds what it misses


def test_bad_pose_targets(ros):
    ros.add_node(IKNode)
    client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    target = fk_base_to_tool(np.zeros(5), ARM)
    response = ros.call(client, pose_request(target, frame='map'))
    assert response.error_code == SolvePoseIK.Response.INVALID_TARGET and 'map' in response.message
    zero = pose_request(target)
    zero.target.pose.orientation.w = 0.0
    response = ros.call(client, zero)
    assert response.error_code == SolvePoseIK.Response.INVALID_TARGET and 'zero norm' in (
        response.message)
    far = target.copy()
    far[0, 3] = 2.0
    response = ros.call(client, pose_request(far))
    assert response.error_code == SolvePoseIK.Response.OUT_OF_REACH


def test_a_bug_after_the_solution_answers_internal_error_without_it(ros, monkeypatch):
    """A failure after fill_answer: INTERNAL_ERROR with the reason, no half-filled solution."""
    import arm_kinematics.nodes.ik_node as ik_node_module

    def broken(*_args, **_kwargs):
        raise RuntimeError('reached pose broke')

    monkeypatch.setattr(ik_node_module, 'pose_stamped', broken)
    ros.add_node(IKNode)
    client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    response = ros.call(client, pose_request(fk_base_to_tool(np.zeros(5), ARM)))
    assert not response.success and response.error_code == response.INTERNAL_ERROR
    assert 'reached pose broke' in response.message
    assert list(response.joint_names) == [] and list(response.positions) == []


class FakeMotionNode:
    """A move_to server in the probe: records each goal, answers as told (reject, abort)."""

    def __init__(self, ros):
        self.goals, self.accept, self.result = [], True, Result(success=True)
        self.server = ActionServer(ros.node, MoveTo, MOVE_TO_ACTION, self.execute,
                                   goal_callback=self.on_goal)

    def on_goal(self, goal):
        self.goals.append(goal)
        return GoalResponse.ACCEPT if self.accept else GoalResponse.REJECT

    def execute(self, handle):
        handle.succeed() if self.result.success else handle.abort()
        return self.result


def click(x, y, z, frame='base_link'):
    message = PointStamped(point=Point(x=float(x), y=float(y), z=float(z)))
    message.header.frame_id = frame
    return message


def logged(logs, words):
    return lambda: any(words in log.msg for log in logs)


def test_clicked_point_sends_a_ptp_goal_only_when_asked(ros):
    node = ros.add_node(IKNode)
    motion = FakeMotionNode(ros)
    logs = ros.collect(Log, '/rosout', 100)
    clicks = ros.node.create_publisher(PointStamped, 'clicked_point', 10)
    try:
        ros.wait_for_subscribers(clicks)
        assert ros.spin_until(node.move_client.server_is_ready)
        clicks.publish(click(0.25, 0.05, 0.05))
        # A click under the ground after it: once its warning is in, the first was handled.
        clicks.publish(click(0.25, 0.0, -0.05))
        assert ros.spin_until(logged(logs, 'clicked point: COLLISION: every IK solution'))
        assert any('wrist_pitch_link and ground' in log.msg for log in logs)
        assert motion.goals == []                  # command_on_click is false by default
        node.set_parameters([Parameter('command_on_click', value=True)])
        clicks.publish(click(0.25, 0.05, 0.05))
        assert ros.spin_until(lambda: len(motion.goals) == 1)
        goal = motion.goals[0]
        assert (goal.target.x, goal.target.y, goal.target.z) == (0.25, 0.05, 0.05)
        assert goal.motion == MoveTo.Goal.PTP and goal.pitch == math.pi / 2 and goal.roll == 0.0
        assert ros.spin_until(logged(logs, 'reached'))
        clicks.publish(click(0.25, -0.05, 0.05, frame='camera_link'))   # refused: not base_link
        clicks.publish(click(0.25, 0.0, -0.05))    # refused by ik_node: under the ground
        clicks.publish(click(5.0, 0.0, 0.0))       # and out of reach
        clicks.publish(click(0.25, 0.05, 0.1))     # in order, after the refused ones
        assert ros.spin_until(lambda: len(motion.goals) == 2)
        assert motion.goals[1].target.z == 0.1
        # motion_node's refusals and failures are warned with its reason.
        motion.accept = False
        clicks.publish(click(0.2, 0.0, 0.1))
        assert ros.spin_until(logged(logs, 'rejected the move_to goal'))
        motion.accept, motion.result = True, Result(
            success=False, error_code=Result.PATH_INFEASIBLE, message='the motion collides')
        clicks.publish(click(0.2, 0.0, 0.12))
        assert ros.spin_until(logged(logs, 'move_to failed: PATH_INFEASIBLE: the motion collides'))
    finally:
        motion.server.destroy()
    result = node.set_parameters([Parameter('click_pitch', value=math.nan)])[0]
    assert not result.successful and 'out of range' in result.reason
    result = node.set_parameters([Parameter('geometry.l1', value=0.5)])[0]
    assert not result.successful                # geometry is read-only


def test_a_click_without_motion_node_is_warned_and_nothing_moves_the_arm(ros):
    ros.add_node(IKNode, parameter_overrides=[Parameter('command_on_click', value=True)])
    logs = ros.collect(Log, '/rosout', 100)
    clicks = ros.node.create_publisher(PointStamped, 'clicked_point', 10)
    ros.wait_for_subscribers(clicks)
    clicks.publish(click(0.25, 0.05, 0.05))
    assert ros.spin_until(logged(logs, 'move_to is not available (is motion_node running?)'))
    # No position step, no trajectory: ik_node publishes to neither.
    assert ros.node.count_publishers(POSITION_COMMAND_TOPIC) == 0
    assert ros.node.count_publishers(TRAJECTORY_TOPIC) == 0


def test_a_click_moves_the_mock_arm_through_motion_node(ros):
    """ik_node and motion_node in processes of their own; the arm reaches the click's IK."""
    start_mock(ros, **{'dynamics.model': 'rigid_body'})
    states = ros.collect(JointState, JOINT_STATES_TOPIC, JOINT_STATE_QOS)
    trajectories = ros.collect(JointTrajectory, TRAJECTORY_TOPIC)
    logs = ros.collect(Log, '/rosout', 100)
    sim_time = ('-p', 'use_sim_time:=true')
    nodes = [Child.node('motion_node', *sim_time),
             Child.node('ik_node', *sim_time, '-p', 'command_on_click:=true')]
    try:
        clicks = ros.node.create_publisher(PointStamped, 'clicked_point', 10)
        ros.wait_for_subscribers(clicks, timeout=3 * DEADLINE_S)
        assert ros.spin_until(lambda: ros.node.count_publishers(TRAJECTORY_TOPIC) > 0,
                              3 * DEADLINE_S)     # motion_node is up
        assert ros.spin_until(lambda: states)
        start = joints(states[-1])
        target = (0.25, 0.05, 0.10)
        expected = ik_collision_free(target, MODEL, seed=start).best
        # Click until motion_node sends a trajectory (ik_node may not have discovered it yet:
        # it then warns and drops the click).
        assert ros.publish_until(clicks, click(*target), lambda: bool(trajectories),
                                 period=1.0, timeout=3 * DEADLINE_S)
        np.testing.assert_allclose(trajectories[0].points[-1].positions, expected, atol=1e-9)
        assert ros.spin_until(lambda: at_rest_at(states[-1], expected), 3 * DEADLINE_S)
        assert math.dist(fk_position(joints(states[-1]), ARM), target) < 1e-3
        assert ros.spin_until(logged(logs, 'reached'), DEADLINE_S)
        assert ros.node.count_publishers(POSITION_COMMAND_TOPIC) == 0
    finally:
        results = [(node.stop(), node.stderr()) for node in nodes]
    for code, err in results:
        assert code == 0, err
        assert 'Traceback' not in err


def joints(state):
    return np.array([state.position[state.name.index(n)] for n in NAMES])


def at_rest_at(state, q, tolerance=2e-3):
    return (np.max(np.abs(joints(state) - q)) < tolerance
            and max(abs(v) for v in state.velocity) < 1e-2)


def test_thousands_of_calls_leave_nothing_behind(ros):
    """
    Sequential calls on one executor pile nothing up: no pending request, task or callback.

    What a pile-up would cost, the time per call after thousands of calls against the first
    ones, is a figure of make bench (bench/pace_bench.py), not an assert.
    """
    ros.add_node(IKNode)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    message = request(0.25, 0.0, 0.05)

    def held():
        return (len(client._pending_requests), len(ros.executor._tasks))

    answers = [ros.call(client, message).success for _ in range(10)]
    after_ten = held()
    answers += [ros.call(client, message).success for _ in range(CALLS)]
    assert all(answers) and len(answers) == CALLS + 10
    # The latest answered request and the executor's last two tasks linger until the next
    # call: a steady few, the same after ten calls as after a thousand more.
    assert held() == after_ten and sum(after_ten) <= 4, (after_ten, held())


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_installed_ik_node_answers_from_its_own_process(ros, executor):
    """Spun by run_node on rclpy's EventsExecutor, or SingleThreadedExecutor when asked."""
    node = Child.node('ik_node', env={**os.environ, EXECUTOR_VARIABLE: executor})
    try:
        client = ros.node.create_client(SolveIK, 'solve_ik')
        response = ros.call(client, request(0.25, 0.05, 0.05))
        assert response.success
        np.testing.assert_allclose(fk_position(response.positions, ARM),
                                   [0.25, 0.05, 0.05], atol=1e-9)
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 0, err
    assert 'Traceback' not in err


def test_an_unknown_executor_is_refused_by_name():
    node = Child.node('ik_node', env={**os.environ, EXECUTOR_VARIABLE: 'multi'})
    assert node.wait(3 * DEADLINE_S)
    code, err = node.stop(), node.stderr()
    assert code == 1 and f"{EXECUTOR_VARIABLE}='multi'" in err and 'Traceback' not in err


@pytest.mark.parametrize('executable, setting', [
    ('ik_node', 'click_pitch:=.nan'), ('ik_node', 'click_roll:=100.0'),
    ('fk_node', 'stale_timeout:=-1.0'),
])
def test_start_up_refuses_what_run_time_refuses(executable, setting):
    """A value the parameter callback or range refuses at run time ends the node at start-up."""
    node = Child.node(executable, '-p', setting)
    assert node.wait(3 * DEADLINE_S)
    code, err = node.stop(), node.stderr()
    assert code == 1 and f'{executable}: configuration error' in err and 'out of range' in err
    assert 'Traceback' not in err


@pytest.mark.parametrize('executable', ['ik_node', 'motion_node'])
@pytest.mark.parametrize('box, missing', [
    ({'size': [0.2, 0.4, 0.05]}, 'center'), ({'center': [0.3, 0.0, 0.025]}, 'size')])
def test_a_box_without_center_or_size_stops_the_node_naming_it(
        tmp_path, executable, box, missing):
    """Both nodes read the collision parameters (ros.collision_parameters) at start-up."""
    path = tmp_path / 'boxes.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'environment': {'boxes': ['table'], 'table': box}}}}))
    node = Child.node(executable, '--params-file', str(path))
    assert node.wait(3 * DEADLINE_S)
    code, err = node.stop(), node.stderr()
    assert code == 1 and f'{executable}: configuration error' in err, err
    assert f"box 'table' (environment.boxes) has no environment.table.{missing}" in err
    assert 'Traceback' not in err


def test_ranges_are_in_the_descriptors(ros):
    node = ros.add_node(IKNode)
    (pitch,) = node.describe_parameters(['click_pitch'])
    assert (pitch.floating_point_range[0].from_value, pitch.floating_point_range[0].to_value) == (
        -2 * math.pi, 2 * math.pi)
