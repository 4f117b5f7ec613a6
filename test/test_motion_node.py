"""motion_node over real DDS on the mock (rigid body, sim time): move_to's goals and their ends."""

import math

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.core.names import JOINT_STATES_TOPIC, MOVE_TO_ACTION
from arm_kinematics.nodes.motion_node import MotionNode
from arm_kinematics.ros.common import JOINT_STATE_QOS
from arm_kinematics_interfaces.action import MoveTo
from geometry_msgs.msg import Point
import numpy as np
import pytest
from ros_harness import DEADLINE_S, start_mock
from sensor_msgs.msg import JointState

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
RIGID_BODY = {'dynamics.model': 'rigid_body'}
Result = MoveTo.Result
REACHED_M = 1e-3            # the tolerance on the measured tool point [m]


def goal(x, y, z, motion=MoveTo.Goal.PTP, **fields):
    return MoveTo.Goal(target=Point(x=float(x), y=float(y), z=float(z)), motion=motion,
                       **fields)


@pytest.fixture
def arm(ros):
    """Start the mock (rigid body, sim time) and motion_node; return the client, the states."""
    start_mock(ros, **RIGID_BODY)
    ros.add_node(MotionNode)
    states = ros.collect(JointState, JOINT_STATES_TOPIC, JOINT_STATE_QOS)
    client = ros.action_client(MoveTo, MOVE_TO_ACTION)
    return client, states


def measured_tool(states):
    q = [states[-1].position[states[-1].name.index(n)] for n in ARM.joint_names]
    return fk_position(q, ARM)


def test_a_ptp_goal_reaches_its_target_and_says_so(ros, arm):
    client, states = arm
    feedback = []
    answer = ros.call_action(client, goal(0.25, 0.05, 0.10), feedback.append, 3 * DEADLINE_S)
    assert answer.result.success, answer.result.message
    assert answer.result.error_code == Result.SUCCESS
    assert answer.result.position_error <= REACHED_M
    assert answer.result.feasible_fraction == 1.0
    planned_s = answer.result.duration         # the planned trajectory's length
    assert planned_s > 0.0
    assert feedback and all(0.0 <= f.progress <= 1.0 for f in feedback)
    assert ros.spin_until(lambda: len(states) > 0)
    assert math.dist(measured_tool(states), (0.25, 0.05, 0.10)) <= REACHED_M


@pytest.mark.parametrize('fields, reason', [
    ({'velocity_scaling': 2.0}, 'velocity_scaling'),
    ({'acceleration_scaling': -0.5}, 'acceleration_scaling'),
    ({'motion': 7}, 'motion'),
    ({'pitch': math.nan}, 'finite'),
])
def test_a_bad_goal_is_aborted_with_the_reason_and_the_node_keeps_serving(
        ros, arm, fields, reason):
    client, _ = arm
    answer = ros.call_action(client, goal(0.25, 0.0, 0.1, **fields))
    assert not answer.result.success
    assert answer.result.error_code == Result.INVALID_GOAL
    assert reason in answer.result.message
    answer = ros.call_action(client, goal(0.25, 0.0, 0.1), timeout=3 * DEADLINE_S)
    assert answer.result.success, answer.result.message


def test_a_target_below_the_ground_is_refused_naming_the_collision(ros, arm):
    client, _ = arm
    answer = ros.call_action(client, goal(0.25, 0.0, -0.05))
    assert answer.result.error_code == Result.COLLISION, answer.result.message
    assert 'ground' in answer.result.message


def test_a_second_goal_while_one_runs_is_rejected_and_cancel_stops_along_the_path(ros, arm):
    client, states = arm
    feedback = []
    first = ros.send_goal(client, goal(0.1, 0.25, 0.15), feedback.append)
    assert first.accepted
    assert ros.spin_until(lambda: feedback)          # it is moving
    second = ros.send_goal(client, goal(0.25, 0.0, 0.1))
    assert not second.accepted
    cancel = first.cancel_goal_async()
    assert ros.spin_until(cancel.done)
    result = first.get_result_async()
    assert ros.spin_until(result.done, 3 * DEADLINE_S)
    assert result.result().result.error_code == Result.CANCELED
    assert max(abs(v) for v in states[-1].velocity) < 1e-2       # at rest
    assert not np.allclose(measured_tool(states), (0.1, 0.25, 0.15), atol=1e-2)
