"""
Fuzzing every subscription, service and parameter callback of fk_node and ik_node directly.

The nodes are built in a RosSession context and their callbacks called with hypothesis-made
messages: any float (NaN, ±inf, huge, subnormal, -0.0), any lengths, names from the arm's,
near misses and arbitrary text, any stamps. Nothing may escape a callback; every failed
answer has a non-empty message and an error code of its .srv (never INTERNAL_ERROR, which
means a caught bug); each decision is checked against an oracle written from the README's
bad-input table. Oversized input (1e6 names, 1e6 positions, a seed of 1e6) is refused with
the reason. The runs are derandomized (a fixed seed per test, no example database), so CI
sees the same cases every time; the number of cases tried is printed.
"""

import collections
import math

from arm_kinematics.core.config import default_config
from arm_kinematics.core.joint_state import MAX_ABS_VALUE, MAX_JOINT_NAMES
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.motion.collision import ik_collision_free
from arm_kinematics.nodes.fk_node import FKNode
from arm_kinematics.nodes.ik_node import IKNode
from arm_kinematics.ros.session import RosSession
from arm_kinematics_interfaces.action import MoveTo
from arm_kinematics_interfaces.srv import ComputeFK, SolveIK, SolvePoseIK
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
NAMES = list(ARM.joint_names)
# Cases per fuzzed callback (bounded, for make test).
EXAMPLES = 500
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
# A solved target must be met this closely [m] (targets are within the arm's 0.6 m reach).
POSITION_TOLERANCE_M = 1e-9
# An answer naming a problem should quote the input, not all of it [characters].
MESSAGE_LIMIT = 10_000
HUGE = 10**6


def error_codes(response_type) -> set:
    """Return the uint8 constants of a response (the .srv's error codes)."""
    values = (getattr(response_type, n) for n in dir(response_type) if n.isupper())
    return {v for v in values if isinstance(v, int)}


SOLVE_IK_CODES = error_codes(SolveIK.Response)
POSE_IK_CODES = error_codes(SolvePoseIK.Response)
CASES: collections.Counter = collections.Counter()

special_floats = st.sampled_from([
    math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308,
    1.7976931348623157e308, -1.7976931348623157e308, 1e-300, 1e300, 1e154, 1e16])
any_float = st.one_of(st.floats(-0.6, 0.6), st.floats(allow_subnormal=True), special_floats)
joint_name = st.one_of(
    st.sampled_from(NAMES),
    st.sampled_from(['', ' ', 'base_yaw ', 'BASE_YAW', 'shoulder\x00', 'elbow/', 'gripper']),
    st.text(max_size=16))
stamps = st.builds(Time, sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))


@st.composite
def names_and_values(draw, value=any_float):
    """Parallel names / values: the arm's in any order (plus extras), or anything at all."""
    names = draw(st.one_of(
        st.permutations(NAMES).map(list),
        st.tuples(st.permutations(NAMES), st.lists(joint_name, max_size=4)).map(
            lambda t: list(t[0]) + t[1]),
        st.lists(joint_name, max_size=8)))
    length = draw(st.one_of(st.just(len(names)), st.integers(0, 10)))
    return names, draw(st.lists(value, min_size=length, max_size=length))


@st.composite
def joint_states(draw):
    names, positions = draw(names_and_values())
    message = JointState(name=names, position=positions)
    message.velocity = draw(st.lists(any_float, max_size=6))
    message.header.stamp = draw(stamps)
    message.header.frame_id = draw(st.text(max_size=8))
    return message


seeds = st.one_of(st.just(JointState()), joint_states())
frames = st.one_of(st.sampled_from(['', 'base_link', 'map', 'base_link ', '/base_link']),
                   st.text(max_size=12))


def expected_positions(names, values):
    """Oracle: the arm's joint values (5,) if the lists are usable, else None."""
    if len(names) > MAX_JOINT_NAMES or len(values) != len(names) or len(set(names)) != len(
            names) or not set(NAMES) <= set(names):
        return None
    q = [values[names.index(n)] for n in NAMES]
    return q if all(math.isfinite(v) and abs(v) <= MAX_ABS_VALUE for v in q) else None


def finite(*values) -> bool:
    return all(math.isfinite(v) for v in values)


@pytest.fixture(scope='module')
def nodes(pytestconfig):
    """fk_node and ik_node in one private context; their publishers record what they send."""
    harness = RosSession('test_probe')
    fk = harness.add_node(FKNode)
    ik = harness.add_node(IKNode)
    ik.set_parameters([Parameter('command_on_click', value=True)])   # exercise the command
    fk.published, ik.commanded = [], []
    fk.pose_publisher.publish = fk.published.append
    ik.move_to = ik.commanded.append          # the move_to goals, kept from motion_node
    yield fk, ik
    harness.close()
    capture = pytestconfig.pluginmanager.getplugin('capturemanager')
    with capture.global_and_fixture_disabled():
        counts = ', '.join(f'{name} {n}' for name, n in sorted(CASES.items()))
        print(f'\n[fuzz] {sum(CASES.values())} cases tried: {counts}')


def check_failed_answer(response, codes):
    assert response.error_code in codes, response
    assert response.error_code != response.INTERNAL_ERROR, f'a caught bug: {response.message}'
    assert not response.success and response.message, response
    assert list(response.positions) == []


# --- fk_node ------------------------------------------------------------------------------------

@FUZZ
@given(message=joint_states())
def test_fk_on_joint_state(nodes, message):
    fk, _ = nodes
    good, refused, sent = fk.input_monitor.good_count, fk.input_monitor.refused_count, len(
        fk.published)
    q = expected_positions(list(message.name), list(message.position))
    CASES['fk_node.on_joint_state'] += 1
    fk.on_joint_state(message)
    if q is None:
        assert fk.input_monitor.refused_count == refused + 1 and len(fk.published) == sent
        assert fk.input_monitor.last_problem
    else:
        assert fk.input_monitor.good_count == good + 1 and len(fk.published) == sent + 1
        pose = fk.published[-1]
        assert pose.header.stamp == message.header.stamp and pose.header.frame_id == 'base_link'
        p = pose.pose.position
        np.testing.assert_allclose((p.x, p.y, p.z), fk_position(q, ARM), rtol=0, atol=1e-12)


@FUZZ
@given(lists=names_and_values())
def test_fk_on_compute_fk(nodes, lists):
    fk, _ = nodes
    names, values = lists
    q = expected_positions(names, values)
    CASES['fk_node.on_compute_fk'] += 1
    response = fk.on_compute_fk(ComputeFK.Request(joint_names=names, positions=values),
                                ComputeFK.Response())
    assert response.success == (q is not None), response
    if q is None:
        assert response.message
    else:
        p, o = response.pose.pose.position, response.pose.pose.orientation
        assert finite(p.x, p.y, p.z, o.x, o.y, o.z, o.w) and response.message == ''
        np.testing.assert_allclose((p.x, p.y, p.z), fk_position(q, ARM), rtol=0, atol=1e-12)


# --- ik_node ------------------------------------------------------------------------------------

def seed_is_bad(seed) -> bool:
    if not seed.name and not seed.position:
        return False
    return expected_positions(list(seed.name), list(seed.position)) is None


@FUZZ
@given(x=any_float, y=any_float, z=any_float, pitch=any_float, roll=any_float, seed=seeds,
       every=st.booleans())
def test_ik_on_solve_ik(nodes, x, y, z, pitch, roll, seed, every):
    CASES['ik_node.on_solve_ik'] += 1
    _, ik = nodes
    request = SolveIK.Request(target=Point(x=x, y=y, z=z), pitch=pitch, roll=roll, seed=seed,
                              all_solutions=every)
    response = ik.on_solve_ik(request, SolveIK.Response())
    Response = SolveIK.Response
    if seed_is_bad(seed):
        check_failed_answer(response, {Response.INVALID_SEED, Response.NOT_FINITE})
        assert response.message.startswith('seed: ')
    elif not finite(x, y, z, pitch, roll):
        check_failed_answer(response, {Response.NOT_FINITE})
    elif response.success:
        assert response.error_code == Response.SUCCESS and response.message == ''
        assert list(response.joint_names) == NAMES
        assert finite(*response.positions)
        assert len(response.alternatives) >= 1 if every else not response.alternatives
        reached = fk_position(response.positions, ARM)
        np.testing.assert_allclose(reached, (x, y, z), rtol=0, atol=POSITION_TOLERANCE_M)
        assert ik.collision.collides(response.positions) is None
    else:
        check_failed_answer(response, {Response.OUT_OF_REACH, Response.INSIDE_OFFSET_CYLINDER,
                                       Response.JOINT_LIMITS, Response.COLLISION})


@FUZZ
@given(frame=frames, position=st.tuples(any_float, any_float, any_float),
       orientation=st.one_of(st.tuples(any_float, any_float, any_float, any_float),
                             st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0))),
       seed=seeds)
def test_ik_on_solve_pose(nodes, frame, position, orientation, seed):
    CASES['ik_node.on_solve_pose'] += 1
    _, ik = nodes
    request = SolvePoseIK.Request(seed=seed)
    request.target.header.frame_id = frame
    p, o = request.target.pose.position, request.target.pose.orientation
    p.x, p.y, p.z = position
    o.x, o.y, o.z, o.w = orientation
    response = ik.on_solve_pose(request, SolvePoseIK.Response())
    Response = SolvePoseIK.Response
    if seed_is_bad(seed):
        check_failed_answer(response, {Response.INVALID_SEED, Response.NOT_FINITE})
    elif frame not in ('', 'base_link'):
        check_failed_answer(response, {Response.INVALID_TARGET})
        assert repr(frame) in response.message
    elif not finite(*orientation, *position):   # a zero quaternion is refused first
        check_failed_answer(response, {Response.NOT_FINITE, Response.INVALID_TARGET})
    elif response.success:
        reached = fk_position(response.positions, ARM)
        np.testing.assert_allclose(reached, position, rtol=0, atol=POSITION_TOLERANCE_M)
        assert 0.0 <= response.orientation_error <= math.pi + 1e-12
        r = response.reached.pose.position
        np.testing.assert_allclose((r.x, r.y, r.z), position, rtol=0, atol=POSITION_TOLERANCE_M)
        assert ik.collision.collides(response.positions) is None
    else:
        check_failed_answer(response, POSE_IK_CODES - {Response.SUCCESS})


@FUZZ
@given(frame=frames, point=st.tuples(any_float, any_float, any_float),
       state=st.one_of(st.none(), joint_states()))
def test_ik_on_clicked_point_and_on_joint_state(nodes, frame, point, state):
    CASES['ik_node.on_clicked_point + on_joint_state'] += 1
    _, ik = nodes
    if state is not None:
        before = ik.latest_joints
        ik.on_joint_state(state)
        q = expected_positions(list(state.name), list(state.position))
        if q is None:
            assert ik.latest_joints is before
        else:
            assert ik.latest_joints.tolist() == q
    message = PointStamped(point=Point(x=point[0], y=point[1], z=point[2]))
    message.header.frame_id = frame
    sent = len(ik.commanded)
    ik.on_clicked_point(message)
    if len(ik.commanded) > sent:
        assert frame in ('', 'base_link') and finite(*point)
        goal = ik.commanded[-1]
        assert (goal.target.x, goal.target.y, goal.target.z) == point
        assert goal.motion == MoveTo.Goal.PTP and finite(goal.pitch, goal.roll)
        assert ik_collision_free(point, ik.collision, goal.pitch, goal.roll).ok


parameter_values = st.one_of(any_float, st.integers(-2**63, 2**63 - 1), st.booleans(),
                             st.text(max_size=8), st.lists(any_float, min_size=1, max_size=3))


@FUZZ
@given(name=st.sampled_from(['click_pitch', 'click_roll', 'command_on_click', 'geometry.l1',
                             'base_frame', 'joint_limits.lower']),
       value=parameter_values)
def test_ik_parameters(nodes, name, value):
    CASES['ik_node parameters'] += 1
    _, ik = nodes
    before = ik.get_parameter(name).value
    (result,) = ik.set_parameters([Parameter(name, value=value)])
    ok = (name in ('click_pitch', 'click_roll') and isinstance(value, float)
          and abs(value) <= 2 * math.pi) or (
              name == 'command_on_click' and isinstance(value, bool))
    assert result.successful == ok, (result.reason, value)
    if not ok:
        assert result.reason and ik.get_parameter(name).value == before
    ik.set_parameters([Parameter('command_on_click', value=True),
                       Parameter('click_pitch', value=math.pi / 2),
                       Parameter('click_roll', value=0.0)])


# --- oversized input ----------------------------------------------------------------------------

def big_joint_state(count: int) -> JointState:
    return JointState(name=[f'j{i}' for i in range(count)], position=[0.0] * count)


def test_a_joint_state_with_a_million_names_is_refused_unread(nodes):
    fk, ik = nodes
    sent, before = len(fk.published), ik.latest_joints
    message = big_joint_state(HUGE)
    message.name[:5] = NAMES                          # the arm's joints are even in there
    fk.on_joint_state(message)
    assert len(fk.published) == sent
    assert fk.input_monitor.last_problem == (
        f'{HUGE} joint names is more than the {MAX_JOINT_NAMES} accepted')
    ik.on_joint_state(message)
    assert ik.latest_joints is before


def test_compute_fk_with_a_million_positions_or_names_is_refused(nodes):
    fk, _ = nodes
    response = fk.on_compute_fk(ComputeFK.Request(joint_names=NAMES, positions=[0.0] * HUGE),
                                ComputeFK.Response())
    assert not response.success and response.message == f'5 names but {HUGE} position values'
    big = big_joint_state(HUGE)
    response = fk.on_compute_fk(ComputeFK.Request(joint_names=big.name, positions=big.position),
                                ComputeFK.Response())
    assert not response.success and 'more than the 1024 accepted' in response.message


@pytest.mark.parametrize('service', ['solve_ik', 'solve_ik_pose'])
def test_a_seed_with_huge_arrays_is_refused(nodes, service):
    _, ik = nodes
    if service == 'solve_ik':
        request, response = SolveIK.Request(target=Point(x=0.25, y=0.05, z=0.05)), (
            SolveIK.Response())
        callback = ik.on_solve_ik
    else:
        request, response = SolvePoseIK.Request(target=PoseStamped()), SolvePoseIK.Response()
        request.target.pose.position = Point(x=0.25, y=0.05, z=0.05)
        callback = ik.on_solve_pose
    request.seed = big_joint_state(HUGE)
    answer = callback(request, response)
    assert answer.error_code == response.INVALID_SEED
    assert answer.message == f'seed: {HUGE} joint names is more than the 1024 accepted'
    # Names within the limit but a million positions: refused for the lengths.
    request.seed = JointState(name=NAMES, position=[0.0] * HUGE)
    answer = callback(request, type(response)())
    assert answer.error_code == response.INVALID_SEED
    assert answer.message == f'seed: 5 names but {HUGE} position values'


# --- found by fuzzing: expected failures until the nodes change ----------------------------------

OVERFLOWING_JOINTS = [0.0, 1e308, 1e308, 0.0, 0.0]   # finite; shoulder + elbow is inf


@pytest.mark.parametrize('callback', ['on_compute_fk', 'on_joint_state'])
def test_finite_joints_whose_sum_overflows_do_not_crash_fk(nodes, callback):
    fk, _ = nodes
    if callback == 'on_compute_fk':
        response = fk.on_compute_fk(
            ComputeFK.Request(joint_names=NAMES, positions=OVERFLOWING_JOINTS),
            ComputeFK.Response())
        assert response.success or response.message
    else:
        fk.on_joint_state(JointState(name=NAMES, position=OVERFLOWING_JOINTS))


@pytest.mark.parametrize('pitch', [1e12, 1e16, 1e300])
def test_a_huge_pitch_is_solved_exactly_or_refused(nodes, pitch):
    _, ik = nodes
    request = SolveIK.Request(target=Point(x=0.25, y=0.05, z=0.05), pitch=pitch)
    response = ik.on_solve_ik(request, SolveIK.Response())
    if response.success:
        reached = fk_position(response.positions, ARM)
        np.testing.assert_allclose(reached, (0.25, 0.05, 0.05), rtol=0,
                                   atol=POSITION_TOLERANCE_M)
    else:
        assert response.message


def test_a_refusal_quotes_a_huge_name_only_in_part(nodes):
    fk, _ = nodes
    response = fk.on_compute_fk(
        ComputeFK.Request(joint_names=['x' * HUGE], positions=[0.0]), ComputeFK.Response())
    assert not response.success and 'missing joint(s)' in response.message
    assert len(response.message) <= MESSAGE_LIMIT, len(response.message)


def test_a_finite_huge_quaternion_is_not_called_not_finite(nodes):
    _, ik = nodes
    request = SolvePoseIK.Request()
    request.target.pose.position = Point(x=0.25, y=0.05, z=0.05)
    request.target.pose.orientation.x, request.target.pose.orientation.w = 1e200, 1.0
    with np.errstate(over='ignore'):
        response = ik.on_solve_pose(request, SolvePoseIK.Response())
    assert response.error_code != SolvePoseIK.Response.NOT_FINITE, response.message
