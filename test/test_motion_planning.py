"""
PTP and LIN plans against independent references.

The tool path by doc/derivation.md's literal matrices, velocities and accelerations by this test's
own finite differences, efforts by a hand-written Newton-Euler recursion, collisions by hand
capsule distances (test/motion_reference.py): none of them shares code with the planner.
"""

import math

from arm_kinematics.core.config import default_config, default_config_path
from arm_kinematics.core.kinematics import ik
from arm_kinematics.motion.planner import MotionPlanner
from arm_kinematics.motion.status import MotionStatus
from arm_kinematics.motion.trajectory import EFFORT_MARGIN, LIMIT_MARGIN
from motion_reference import (
    arm_segments, chain_frames, links_from_parameters, newton_euler, segment_distance,
    tool_point)
import numpy as np
import pytest
import yaml

ARM = default_config()


def flat(tree, prefix=''):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flat(value, prefix + key + '.'))
        else:
            out[prefix + key] = value
    return out


PARAMS = flat(yaml.safe_load(default_config_path().read_text())['/**']['ros__parameters'])
GEOMETRY = {k: PARAMS['geometry.' + k] for k in ('l0', 'l1', 'l2', 'l3', 'd1', 'd2')}
LINKS = links_from_parameters(PARAMS)
VELOCITY = np.array(PARAMS['joint_limits.velocity'])
ACCELERATION = np.array(PARAMS['joint_limits.acceleration'])
EFFORT = np.array(PARAMS['joint_limits.effort'])
RADIUS = {'base_link': PARAMS['collision.base_radius'],
          **dict(zip(('base_yaw_link', 'shoulder_link', 'elbow_link', 'wrist_pitch_link'),
                     PARAMS['collision.link_radius']))}
# The line: 0.3 m across the front, tool straight down.
LINE_START, LINE_END = np.array([0.30, -0.15, 0.10]), np.array([0.30, 0.15, 0.10])
# This test's grid [s] and its finite differences' slack for rounding [1].
STEP_S = 0.001
FD_SLACK = 1e-6
LINE_TOLERANCE_M = 1e-6


@pytest.fixture(scope='module')
def planner():
    return MotionPlanner(ARM)


@pytest.fixture(scope='module')
def line(planner):
    q_start = ik(LINE_START, ARM).best
    plan = planner.lin(q_start, LINE_END)
    assert plan.ok, plan.message
    return q_start, plan


def fine_grid(trajectory, step=STEP_S):
    times = np.linspace(0.0, trajectory.duration, int(math.ceil(trajectory.duration / step)) + 1)
    return times, trajectory.sample(times)[0]


def differences(times, q):
    """Return velocity and acceleration at the interior points, by central differences."""
    h = times[1] - times[0]
    return (q[2:] - q[:-2]) / (2 * h), (q[2:] - 2 * q[1:-1] + q[:-2]) / (h * h)


def assert_within_limits(trajectory, velocity_scaling=1.0, acceleration_scaling=1.0):
    times, q = fine_grid(trajectory)
    qd, qdd = differences(times, q)
    assert np.all(np.abs(qd) <= VELOCITY * velocity_scaling * (1 + FD_SLACK))
    assert np.all(np.abs(qdd) <= ACCELERATION * acceleration_scaling * (1 + FD_SLACK))
    # Effort by the hand-written recursion, friction included, with effort headroom kept.
    effort = np.array([newton_euler(*row, GEOMETRY, LINKS) for row in zip(q[1:-1], qd, qdd)])
    assert np.all(np.abs(effort) <= EFFORT * (1 - EFFORT_MARGIN) * (1 + 1e-3))
    assert np.all(q >= np.array(ARM.lower)) and np.all(q <= np.array(ARM.upper))
    return times, q, qd, qdd


# --- LIN ---------------------------------------------------------------------------------

def test_lin_tool_point_stays_on_the_line_by_the_literal_chain(line):
    q_start, plan = line
    times, q = fine_grid(plan.trajectory)
    points = np.array([tool_point(row, GEOMETRY) for row in q])
    direction = (LINE_END - LINE_START) / np.linalg.norm(LINE_END - LINE_START)
    along = (points - LINE_START) @ direction
    off_line = points - LINE_START - along[:, None] * direction
    assert np.abs(off_line).max() <= LINE_TOLERANCE_M
    assert along.min() >= -LINE_TOLERANCE_M
    assert along.max() <= np.linalg.norm(LINE_END - LINE_START) + LINE_TOLERANCE_M
    np.testing.assert_allclose(points[0], LINE_START, atol=LINE_TOLERANCE_M)
    np.testing.assert_allclose(points[-1], LINE_END, atol=LINE_TOLERANCE_M)
    assert np.all(np.diff(along) >= -1e-12)        # forward only, never back


def test_lin_interpolates_pitch_and_roll_with_the_distance_along_the_line(planner):
    q_start = ik(LINE_START, ARM, pitch=1.2, roll=-0.4).best
    plan = planner.lin(q_start, LINE_END, pitch=1.6, roll=0.5)
    assert plan.ok, plan.message
    times, q = fine_grid(plan.trajectory)
    for row in q[::20]:
        tool = chain_frames(row, GEOMETRY)[3]
        fraction = (tool[:3, 3] - LINE_START) @ (LINE_END - LINE_START) / 0.3 ** 2
        pitch, roll = 1.2 + 0.4 * fraction, -0.4 + 0.9 * fraction
        # Tool x axis: Rz(yaw) Ry(pitch) x; its height component is -sin(pitch).
        assert -tool[2, 0] == pytest.approx(math.sin(pitch), abs=1e-9)
        # Roll: the tool's y axis turns about x: its height component is cos(pitch) sin(roll).
        assert tool[2, 1] == pytest.approx(math.cos(pitch) * math.sin(roll), abs=1e-9)


def test_lin_stays_on_its_start_branch_without_a_flip(line):
    q_start, plan = line
    times, q = fine_grid(plan.trajectory)
    np.testing.assert_allclose(q[0], q_start, atol=1e-12)
    assert np.abs(np.diff(q, axis=0)).max() < 0.01          # no jump on a 1 ms grid
    assert np.all(np.sign(q[:, 2]) == np.sign(q_start[2]))  # the elbow stays on its side


def test_lin_velocity_acceleration_and_effort_within_limits(line):
    assert_within_limits(line[1].trajectory)


def test_lin_starts_and_ends_at_rest(line):
    trajectory = line[1].trajectory
    _, qd, qdd = trajectory.sample(np.array([0.0, trajectory.duration]))
    assert np.abs(qd).max() == 0.0


def test_lin_is_time_optimal_some_limit_active_on_every_interval(line, planner):
    _, plan = line
    trajectory, limits = plan.trajectory, plan.limits
    torque_bound = limits.effort - planner.dynamics.damping * limits.velocity
    times = trajectory.times
    inside = 1e-9
    active = []
    for t0, t1 in zip(times[:-1], times[1:]):
        ends = np.array([t0 + inside, t1 - inside])
        q, qd, qdd = trajectory.sample(ends)
        ratios = [np.abs(qd) / limits.velocity, np.abs(qdd) / limits.acceleration]
        effort = np.array([newton_euler(*row, GEOMETRY, LINKS) for row in zip(q, qd, qdd)])
        ratios.append(np.abs(effort) / torque_bound)
        active.append(max(r.max() for r in ratios) >= 1 - 1e-3)
    # TOPP-RA switches from one limit to the next inside one interval of its grid, where the
    # path acceleration blends the two: those intervals alone may have no limit active, one
    # per switch (accelerate -> cruise at the velocity limit -> decelerate).
    idle = np.flatnonzero(~np.array(active))
    assert len(idle) <= 2 and np.all(np.diff(idle) > 1), idle
    assert 0 not in idle and len(active) - 1 not in idle


def test_lin_below_the_ground_is_refused_where_the_wrist_meets_it(planner):
    q_start = ik(LINE_START, ARM).best
    below = np.array([0.30, 0.15, -0.05])
    plan = planner.lin(q_start, below)
    assert plan.status is MotionStatus.PATH_INFEASIBLE and plan.trajectory is None
    assert 'ground' in plan.message and 'feasible for' in plan.message
    # By hand: straight down, the tool point is the wrist capsule's lowest point; its cap meets
    # the ground when the tool point is one wrist radius above it.
    expected = (LINE_START[2] - RADIUS['wrist_pitch_link']) / (LINE_START[2] - below[2])
    assert plan.fraction == pytest.approx(expected, abs=0.01)
    assert plan.fraction <= expected


def test_lin_out_of_the_workspace_is_refused_naming_where(planner):
    q_start = ik(LINE_START, ARM).best
    plan = planner.lin(q_start, (0.60, 0.15, 0.10))
    assert plan.status is MotionStatus.PATH_INFEASIBLE
    assert 'edge of the workspace' in plan.message or 'out of reach' in plan.message
    assert 0.2 < plan.fraction < 0.6
    x, y, z = (float(v) for v in plan.message.split('at (')[1].split(')')[0].split(','))
    # The reported point is on the line, where the wrist is all but the arm's reach away from
    # the shoulder: in the arm's plane (2 d1 beside the base axis), the tool point (straight
    # down) is d2 beyond the wrist and l3 below it.
    assert z == pytest.approx(0.10, abs=1e-4)
    g = GEOMETRY
    reach = math.sqrt(x * x + y * y - (2 * g['d1']) ** 2)
    wrist = math.hypot(reach - g['d2'], z + g['l3'] - g['l0'])
    assert 0.38 < wrist <= 0.4 + 1e-3


def test_lin_through_the_base_column_is_refused_naming_it(planner):
    q_start = ik(LINE_START, ARM).best
    plan = planner.lin(q_start, (0.0, 0.0, 0.10))
    assert plan.status is MotionStatus.PATH_INFEASIBLE and 'base_link' in plan.message
    assert 0.5 < plan.fraction < 1.0


@pytest.mark.parametrize('target', [(math.nan, 0.0, 0.1), (0.3, math.inf, 0.1)])
def test_lin_with_a_bad_target_is_refused(planner, target):
    plan = planner.lin(ik(LINE_START, ARM).best, target)
    assert plan.status is MotionStatus.NOT_FINITE


# --- PTP ---------------------------------------------------------------------------------

START = np.array([0.5, -1.0, 1.5, 1.0, 0.0])
GOAL = np.array([-0.5, -0.8, 1.2, 1.2, 1.0])


def test_ptp_joints_start_and_stop_together(planner):
    plan = planner.ptp(START, GOAL)
    assert plan.ok, plan.message
    times, q = fine_grid(plan.trajectory)
    qd, _ = differences(times, q)
    np.testing.assert_allclose(q[0], START, atol=1e-12)
    np.testing.assert_allclose(q[-1], GOAL, atol=1e-12)
    # Every joint is moving at every interior instant and none arrives early.
    assert np.all(np.abs(qd[1:-1]) > 0.0)
    for joint in range(5):
        away = np.abs(q[:, joint] - GOAL[joint]) > 1e-9
        assert away[:-2].all()


def test_ptp_is_time_optimal_some_limit_active_at_every_instant(planner):
    plan = planner.ptp(START, GOAL)
    limits = plan.limits
    times = np.linspace(0.0, plan.trajectory.duration, 1001)[1:-1]
    _, qd, qdd = plan.trajectory.sample(times)
    active = np.maximum(np.abs(qd) / limits.velocity, np.abs(qdd) / limits.acceleration)
    assert np.all(active.max(axis=1) >= 1 - 1e-9)
    # ... and the planning margin holds: the peaks are the configured limits less the margin.
    assert (np.abs(qd) / VELOCITY).max() == pytest.approx(1 - LIMIT_MARGIN, abs=1e-9)


def test_ptp_within_limits(planner):
    assert_within_limits(planner.ptp(START, GOAL).trajectory)


def test_ptp_scaling_slows_it(planner):
    fast = planner.ptp(START, GOAL)
    slow = planner.ptp(START, GOAL, velocity_scaling=0.5, acceleration_scaling=0.25)
    assert slow.ok and slow.trajectory.duration > fast.trajectory.duration
    assert_within_limits(slow.trajectory, 0.5, 0.25)


@pytest.mark.parametrize('scaling', [0.0, 1.5, -0.1])
def test_scalings_outside_zero_to_one_are_refused(planner, scaling):
    with pytest.raises(ValueError, match=r'velocity_scaling must be in \(0, 1\]'):
        planner.ptp(START, GOAL, velocity_scaling=scaling)


def test_ptp_with_jerk_limits_keeps_them(planner):
    jerk = np.array([100.0, 100.0, 100.0, 150.0, 200.0])
    limited = MotionPlanner(ARM.replace(jerk=tuple(jerk)))
    plan = limited.ptp(START, GOAL)
    assert plan.ok and plan.trajectory.duration > planner.ptp(START, GOAL).trajectory.duration
    times, q = fine_grid(plan.trajectory)
    h = times[1] - times[0]
    third = (q[3:] - 3 * q[2:-1] + 3 * q[1:-2] - q[:-3]) / h ** 3
    assert np.all(np.abs(third) <= jerk * (1 + 1e-3))
    assert_within_limits(plan.trajectory)


def test_ptp_lowers_its_accelerations_to_keep_the_effort_limits():
    weak = ARM.replace(effort=(10.0, 1.5, 6.0, 3.0, 1.0))
    plan = MotionPlanner(weak).ptp(START, GOAL)
    assert plan.ok, plan.message
    times, q = fine_grid(plan.trajectory)
    qd, qdd = differences(times, q)
    effort = np.array([newton_euler(*row, GEOMETRY, LINKS) for row in zip(q[1:-1], qd, qdd)])
    assert np.abs(effort[:, 1]).max() <= 1.5 * (1 - EFFORT_MARGIN) * (1 + 1e-3)


def test_ptp_beyond_the_effort_limits_at_rest_is_refused():
    too_weak = ARM.replace(effort=(10.0, 0.5, 6.0, 3.0, 1.0))    # gravity needs ~0.8 N m
    plan = MotionPlanner(too_weak).ptp(START, GOAL)
    assert plan.status is MotionStatus.PATH_INFEASIBLE and 'effort' in plan.message


def test_ptp_through_the_ground_is_refused_where_a_hand_distance_agrees(planner):
    start = np.array([0.5, -2.3, -0.4, 0.9, -1.7])
    goal = np.array([-0.6, -2.4, -2.1, -1.4, -0.4])
    plan = planner.ptp(start, goal)
    assert plan.status is MotionStatus.PATH_INFEASIBLE
    assert 'wrist_pitch_link and ground' in plan.message and 0.0 < plan.fraction < 1.0
    # The planner's motion, sampled finely: the wrist's lowest point goes below its radius.
    trajectory = MotionPlanner(ARM, check_collisions=False).ptp(start, goal).trajectory
    _, q = fine_grid(trajectory)
    heights = np.array([min(p[2] for p in arm_segments(row, GEOMETRY)['wrist_pitch_link'])
                        for row in q])
    first = np.flatnonzero(heights < RADIUS['wrist_pitch_link'])[0]
    assert plan.fraction == pytest.approx(first / (len(q) - 1), abs=0.02)


def test_ptp_to_a_pose_picks_a_free_branch_whose_motion_is_free(planner):
    plan = planner.ptp_to(START, (0.3, 0.0, 0.1))
    assert plan.ok
    np.testing.assert_allclose(tool_point(plan.q_goal, GEOMETRY), (0.3, 0.0, 0.1), atol=1e-9)
    for first, second in planner.collision.pairs:
        if 'ground' in (first, second):
            continue
        segments = arm_segments(plan.q_goal, GEOMETRY)
        assert segment_distance(*segments[first], *segments[second]) > (
            RADIUS[first] + RADIUS[second])


def test_ptp_to_a_pose_below_the_ground_is_a_collision(planner):
    plan = planner.ptp_to(START, (0.3, 0.0, -0.05))
    assert plan.status is MotionStatus.COLLISION and 'ground' in plan.message


def test_ptp_endpoints_are_checked(planner):
    assert planner.ptp(START, [0, 0, 0, 0, math.nan]).status is MotionStatus.NOT_FINITE
    assert planner.ptp(START, [0, 0, 0, 0, 4.0]).status is MotionStatus.JOINT_LIMITS
    assert planner.ptp(START, [0, math.pi / 2, 0, 0, 0]).status is MotionStatus.COLLISION


def test_a_motion_to_where_the_arm_is_stays_put(planner):
    q_start = ik(LINE_START, ARM).best
    for plan in (planner.ptp(q_start, q_start), planner.lin(q_start, LINE_START)):
        assert plan.ok and plan.trajectory.duration == 0.0
        q, qd, _ = plan.trajectory.sample(np.array([0.0, 1.0]))
        np.testing.assert_allclose(q, [q_start, q_start], atol=1e-12)
        assert not qd.any()


def test_lin_scaling_takes_numpy_scalars_and_slows_it(planner, line):
    q_start, fast = line
    slow = planner.lin(q_start, LINE_END, velocity_scaling=np.float32(0.5),
                       acceleration_scaling=np.float64(0.5))
    assert slow.ok and slow.trajectory.duration > fast.trajectory.duration
    assert_within_limits(slow.trajectory, 0.5, 0.5)


def test_lin_turning_only_the_wrist_keeps_the_tool_point_still(planner):
    q_start = ik(LINE_START, ARM).best
    plan = planner.lin(q_start, LINE_START, roll=1.0)
    assert plan.ok and plan.trajectory.duration > 0.0
    _, q = fine_grid(plan.trajectory)
    points = np.array([tool_point(row, GEOMETRY) for row in q])
    assert np.abs(points - LINE_START).max() <= LINE_TOLERANCE_M
    assert q[-1, 4] == pytest.approx(1.0, abs=1e-9)


def test_lin_rolls_the_long_way_when_the_short_one_passes_the_roll_limit(planner):
    q_start = ik(LINE_START, ARM, roll=3.0).best
    plan = planner.lin(q_start, LINE_END, roll=-3.0)
    assert plan.ok, plan.message
    _, q = fine_grid(plan.trajectory)
    assert q[0, 4] == pytest.approx(3.0) and q[-1, 4] == pytest.approx(-3.0)
    assert np.all(np.abs(q[:, 4]) <= math.pi)


def test_lin_under_a_weak_shoulder_keeps_its_effort_limit():
    weak = ARM.replace(effort=(10.0, 1.2, 6.0, 3.0, 1.0))
    planner = MotionPlanner(weak)
    plan = planner.lin(ik(LINE_START, ARM).best, (0.15, 0.0, 0.30))
    assert plan.ok, plan.message
    times, q = fine_grid(plan.trajectory)
    qd, qdd = differences(times, q)
    effort = np.array([newton_euler(*row, GEOMETRY, LINKS) for row in zip(q[1:-1], qd, qdd)])
    share = np.abs(effort[:, 1]).max() / (1.2 * (1 - EFFORT_MARGIN))
    assert 0.9 < share <= 1 + 1e-3         # the torque limit is what bounds this motion
    strong = MotionPlanner(ARM).lin(ik(LINE_START, ARM).best, (0.15, 0.0, 0.30))
    assert strong.trajectory.duration < plan.trajectory.duration


def test_jerk_limits_bind_ptp_only_a_lin_keeps_its_full_speed(planner, line):
    limited = MotionPlanner(ARM.replace(jerk=(100.0, 100.0, 100.0, 150.0, 200.0)))
    q_start, plan = line
    lin = limited.lin(q_start, LINE_END)
    assert lin.ok and lin.limits.jerk is None and 'jerk' not in lin.report.ratios
    assert lin.trajectory.duration == pytest.approx(plan.trajectory.duration)


def test_a_lin_from_the_stretched_arm_is_refused_pointing_to_ptp(planner):
    plan = planner.lin(np.zeros(5), (0.3, 0.0, 0.1))
    assert plan.status is MotionStatus.PATH_INFEASIBLE and plan.fraction == 0.0
    assert 'elbow is straight' in plan.message and 'PTP first' in plan.message
    assert planner.ptp_to(np.zeros(5), (0.3, 0.0, 0.1)).ok
