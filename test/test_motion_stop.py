"""
A cancelled motion comes to rest along its path, within the limits, without a jump.

References as in test_motion_planning: the literal chain, this test's finite differences and
the hand-written Newton-Euler recursion.
"""

import math

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import ik
from arm_kinematics.motion.planner import MotionPlanner
from arm_kinematics.motion.status import MotionStatus
from arm_kinematics.motion.stop import Remainder
from motion_reference import tool_point
import numpy as np
import pytest
from test_motion_planning import (
    assert_within_limits, fine_grid, GEOMETRY, LINE_START, LINE_TOLERANCE_M)

ARM = default_config()
FRACTIONS = (0.05, 0.2, 0.5, 0.8, 0.97)


@pytest.fixture(scope='module')
def planner():
    return MotionPlanner(ARM)


@pytest.fixture(scope='module')
def plans(planner):
    q_start = ik(LINE_START, ARM).best
    far = ik((0.15, 0.25, 0.25), ARM, pitch=1.2).best
    return {'LIN': planner.lin(q_start, (0.15, 0.25, 0.25), pitch=1.2),
            'PTP': planner.ptp(q_start, far)}


def state(trajectory, time):
    q, qd, qdd = trajectory.sample(np.array([time]))
    return q[0], qd[0]


@pytest.mark.parametrize('kind', ['LIN', 'PTP'])
@pytest.mark.parametrize('fraction', FRACTIONS)
def test_a_stop_joins_the_motion_and_ends_at_rest_within_limits(planner, plans, kind,
                                                                fraction):
    plan = plans[kind]
    assert plan.ok, plan.message
    cancel = fraction * plan.trajectory.duration
    stop = planner.stop(plan, cancel)
    assert stop.status is MotionStatus.OK, stop.message
    # No jump: position and velocity continue those of the motion at the cancel instant.
    q_then, qd_then = state(plan.trajectory, cancel)
    q_now, qd_now = state(stop.trajectory, 0.0)
    np.testing.assert_allclose(q_now, q_then, atol=1e-9)
    np.testing.assert_allclose(qd_now, qd_then, atol=1e-6)
    _, qd_end = state(stop.trajectory, stop.trajectory.duration)
    assert np.abs(qd_end).max() == 0.0
    assert stop.trajectory.duration <= plan.trajectory.duration - cancel + 1e-9
    assert_within_limits(stop.trajectory)


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_a_lin_stop_keeps_the_tool_point_on_the_line(planner, plans, fraction):
    plan = plans['LIN']
    stop = planner.stop(plan, fraction * plan.trajectory.duration)
    _, q = fine_grid(stop.trajectory)
    points = np.array([tool_point(row, GEOMETRY) for row in q])
    start = tool_point(plan.trajectory.positions(np.array([0.0]))[0], GEOMETRY)
    direction = np.array((0.15, 0.25, 0.25)) - start
    direction /= np.linalg.norm(direction)
    off = (points - start) - ((points - start) @ direction)[:, None] * direction
    assert np.abs(off).max() <= LINE_TOLERANCE_M
    assert np.all(np.diff((points - start) @ direction) >= -1e-12)     # no way back


@pytest.mark.parametrize('fraction', FRACTIONS)
def test_a_ptp_stop_keeps_the_joints_on_their_line(planner, plans, fraction):
    plan = plans['PTP']
    stop = planner.stop(plan, fraction * plan.trajectory.duration)
    _, q = fine_grid(stop.trajectory)
    start, goal = plan.trajectory.path.dense_q
    along = (q - start) @ (goal - start) / np.sum((goal - start) ** 2)
    np.testing.assert_allclose(q, start + along[:, None] * (goal - start), atol=1e-9)


def test_a_stop_early_in_a_long_motion_is_shorter_than_the_rest(planner, plans):
    plan = plans['PTP']
    stop = planner.stop(plan, 0.3 * plan.trajectory.duration)
    assert stop.trajectory.duration < 0.6 * plan.trajectory.duration


def test_a_stop_at_rest_or_after_the_end_stays_put(planner, plans):
    plan = plans['PTP']
    start = plan.trajectory.path.dense_q[0]
    for time, where in ((0.0, start), (-1.0, start), (plan.trajectory.duration, plan.q_goal),
                        (math.inf, plan.q_goal)):
        stop = planner.stop(plan, time)
        assert stop.ok and isinstance(stop.trajectory, Remainder)
        assert stop.trajectory.duration == 0.0
        np.testing.assert_allclose(stop.q_goal, where, atol=1e-12)


def test_points_to_send_cover_the_motion_every_step_and_end_at_rest(plans):
    from arm_kinematics.motion.trajectory import trajectory_points
    trajectory = plans['LIN'].trajectory
    times, q, qd, qdd = trajectory_points(trajectory, 0.01)
    assert times[0] == 0.0 and times[-1] == trajectory.duration
    steps = np.diff(times)          # the last one no sliver: 0.5 to 1.5 steps
    assert np.all(steps[:-1] == pytest.approx(0.01)) and 0.005 <= steps[-1] < 0.015
    assert q.shape == qd.shape == qdd.shape == (len(times), 5)
    assert not qd[-1].any()
    one = trajectory_points(Remainder(trajectory, 0.0, hold=True))
    assert one[0].tolist() == [0.0] and one[1].shape == (1, 5)
    with pytest.raises(ValueError, match='step must be > 0'):
        trajectory_points(trajectory, 0.0)
