"""A move_to goal carried out on sampled joint states: reached, not reached, canceled, refused."""

import math
import re

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import ik
from arm_kinematics.motion.execution import (
    Feedback, MotionKind, MoveExecution, MoveGoal, REACHED_TOLERANCE_M, Result,
    SETTLE_TIMEOUT_S)
from arm_kinematics.motion.planner import MotionPlanner
from arm_kinematics.motion.status import MotionStatus
from motion_reference import tool_point
import numpy as np
import pytest

ARM = default_config()
GEOMETRY = {k: getattr(ARM, k) for k in ('l0', 'l1', 'l2', 'l3', 'd1', 'd2')}
START = ik((0.30, -0.15, 0.10), ARM).best
TARGET = (0.30, 0.15, 0.10)
T0 = 100.0          # the joint states' clock at the goal [s]
STEP = 0.01         # joint-state period [s]


@pytest.fixture(scope='module')
def planner():
    return MotionPlanner(ARM)


def run(execution, until, arm=None):
    """Feed the planned motion itself as the measured state (or ``arm(t)``) until a result."""
    answers = []
    for time in np.arange(T0, T0 + until, STEP):
        if arm is None:
            q, qd, _ = execution.trajectory.sample(np.array([time - execution.started]))
            q, qd = q[0], qd[0]
        else:
            q, qd = arm(time)
        answers.append(execution.on_joint_state(time, q, qd))
        if isinstance(answers[-1], Result):
            break
    return answers


@pytest.mark.parametrize('motion', [MotionKind.PTP, MotionKind.LIN])
def test_a_tracked_motion_is_reached_with_feedback_on_the_way(planner, motion):
    execution = MoveExecution(planner, MoveGoal(TARGET, motion=motion), START, T0)
    assert execution.result is None
    times, q, qd, qdd = execution.points()
    planned_s = execution.trajectory.duration       # the plan's length, not a timing
    assert times[-1] == planned_s and not qd[-1].any()
    answers = run(execution, execution.trajectory.duration + 1.0)
    result = answers[-1]
    assert result.success and result.code is MotionStatus.OK
    assert result.position_error <= REACHED_TOLERANCE_M and result.fraction == 1.0
    feedback = [a for a in answers if isinstance(a, Feedback)]
    progress = [f.progress for f in feedback]
    assert progress == sorted(progress) and progress[0] == 0.0
    assert max(f.tracking_error for f in feedback) < 1e-9
    np.testing.assert_allclose(feedback[0].tool_point, tool_point(START, GEOMETRY), atol=1e-9)


def test_an_arm_that_does_not_move_fails_after_the_settle_time(planner):
    execution = MoveExecution(planner, MoveGoal(TARGET), START, T0)
    answers = run(execution, execution.trajectory.duration + SETTLE_TIMEOUT_S + 1.0,
                  arm=lambda t: (START, np.zeros(5)))
    result = answers[-1]
    assert result.code is MotionStatus.NOT_REACHED and 'did not settle' in result.message
    assert result.position_error == pytest.approx(0.3, abs=1e-6)
    assert answers[-2].tracking_error > 0.1       # the feedback said it was lagging


def test_a_canceled_motion_stops_along_its_path_and_ends_canceled(planner):
    execution = MoveExecution(planner, MoveGoal(TARGET, motion=MotionKind.LIN), START, T0)
    halfway = T0 + 0.5 * execution.trajectory.duration
    q_then = execution.trajectory.sample(np.array([halfway - T0]))[0][0]
    times, q, qd, _ = execution.cancel(halfway)
    np.testing.assert_allclose(q[0], q_then, atol=1e-9)
    assert not qd[-1].any()
    for time in np.arange(halfway, halfway + 2.0, STEP):
        sample = execution.trajectory.sample(np.array([time - halfway]))
        answer = execution.on_joint_state(time, sample[0][0], sample[1][0])
        if isinstance(answer, Result):
            break
    assert answer.code is MotionStatus.CANCELED and not answer.success
    # It stopped short of the target, on the line (y between the ends, z unchanged).
    stopped = tool_point(q[-1], GEOMETRY)
    assert -0.15 < stopped[1] < 0.15 and stopped[2] == pytest.approx(0.10, abs=1e-6)


@pytest.mark.parametrize('goal, words', [
    (MoveGoal((math.nan, 0.0, 0.1)), 'must be finite'),
    (MoveGoal(TARGET, pitch=math.inf), 'must be finite'),
    (MoveGoal(TARGET, velocity_scaling=2.0), r'velocity_scaling must be in \(0, 1\]'),
    (MoveGoal(TARGET, acceleration_scaling=-0.5), 'acceleration_scaling must be in'),
    (MoveGoal(TARGET, motion=7), 'motion must be PTP'),
])
def test_bad_goals_are_refused_with_the_reason(planner, goal, words):
    execution = MoveExecution(planner, goal, START, T0)
    assert execution.result.code is MotionStatus.INVALID_GOAL
    assert re.search(words, execution.result.message)
    assert execution.on_joint_state(T0, START, np.zeros(5)) is execution.result


def test_a_scaling_of_zero_means_one(planner):
    zero = MoveExecution(planner, MoveGoal(TARGET, velocity_scaling=0.0,
                                           acceleration_scaling=0.0), START, T0)
    one = MoveExecution(planner, MoveGoal(TARGET), START, T0)
    planned_zero_s, planned_one_s = zero.trajectory.duration, one.trajectory.duration
    assert planned_zero_s == pytest.approx(planned_one_s)


def test_goals_the_planner_refuses_end_at_once_with_its_code(planner):
    below = MoveExecution(planner, MoveGoal((0.3, 0.0, -0.05)), START, T0)
    assert below.result.code is MotionStatus.COLLISION and 'ground' in below.result.message
    line = MoveExecution(planner, MoveGoal((0.3, 0.15, -0.05), motion=MotionKind.LIN), START,
                         T0)
    assert line.result.code is MotionStatus.PATH_INFEASIBLE
    assert 0.0 < line.result.fraction < 1.0


def test_the_move_to_action_carries_the_planners_codes_and_kinds():
    """MoveTo.action's constants spell MotionStatus and MotionKind (one list, read as text)."""
    import pathlib
    text = (pathlib.Path(__file__).resolve().parents[1] / 'arm_kinematics_interfaces' / 'action'
            / 'MoveTo.action').read_text()
    goal, result, _ = text.split('\n---\n')

    def constants(section):
        found = {}
        for line in section.splitlines():
            words = line.split('#')[0].split()
            if len(words) == 2 and words[0] == 'uint8' and '=' in words[1]:
                name, value = words[1].split('=')
                found[name] = int(value)
        return found

    assert constants(goal) == {kind.name: int(kind) for kind in MotionKind}
    codes = constants(result)
    codes['OK'] = codes.pop('SUCCESS')
    del codes['INTERNAL_ERROR']
    assert codes == {status.name: int(status) for status in MotionStatus}
