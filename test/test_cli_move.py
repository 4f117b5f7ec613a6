"""
``arm-kinematics move`` over real DDS: motion_node and the mock (rigid body, sim time).

The CLI runs as a child process; motion_node and the mock run in the test's session, which
spins while the child runs. Every check is on the measured ``joint_states`` (FK of the measured
joints, the published velocities) and every wait is on an event with a deadline.
"""

import json
import math
import signal

from arm_kinematics.cli.main import main as cli_main
from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_base_to_tool_batch
from arm_kinematics.core.names import JOINT_STATES_TOPIC, stamp_seconds
from arm_kinematics.nodes.motion_node import MotionNode
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import JOINT_STATE_QOS
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, start_mock
from sensor_msgs.msg import JointState

ARM = default_config()
LINE_START, LINE_END = (0.30, -0.15, 0.10), (0.30, 0.15, 0.10)   # the 0.3 m LIN [m]
LINE_TOLERANCE_M = 2e-3      # the measured tool point to the line, while moving [m]
SPEED_MARGIN = 1.05          # measured joint speeds within this much of their limits [1]
SETTLED_M = 1e-3             # the measured tool point to the target at the end [m]
STILL_RAD = 1e-4             # a refused goal: the joints move no more than this [rad]
WATCH_S = 0.5                # ... over this much stream time after the refusal [s]
MOVE_DEADLINE_S = 6 * DEADLINE_S


def joints(states, key='position'):
    """Return (N, 5) joint values of the samples, in the arm's order."""
    return np.array([[getattr(s, key)[s.name.index(n)] for n in ARM.joint_names]
                     for s in states])


def tool_points(states):
    """Return the measured tool points (N, 3) [m]: FK of the samples' joints."""
    return fk_base_to_tool_batch(joints(states), ARM)[:, :3, 3]


def line_distance(points, start, end):
    """Return each point's distance to the segment start-end [m]."""
    start, end = np.asarray(start), np.asarray(end)
    axis = end - start
    s = np.clip((points - start) @ axis / (axis @ axis), 0.0, 1.0)
    return np.linalg.norm(points - (start + s[:, None] * axis), axis=1)


@pytest.fixture
def arm(ros):
    """Start the mock (rigid body, sim time) and motion_node; return the joint states."""
    start_mock(ros, **{'dynamics.model': 'rigid_body'})
    ros.add_node(MotionNode)
    states = ros.collect(JointState, JOINT_STATES_TOPIC, JOINT_STATE_QOS)
    assert ros.spin_until(lambda: states)
    return states


def move(ros, children, *args):
    """Run ``arm-kinematics move ARGS`` to its end, spinning the session; return the child."""
    child = Child([INSTALL_LIB / 'arm-kinematics', 'move', *map(str, args)])
    children.append(child)
    assert ros.spin_until(lambda: not child.alive(), MOVE_DEADLINE_S), child.stderr()
    return child


@pytest.mark.ros
@pytest.mark.slow
def test_a_lin_keeps_the_measured_tool_on_the_line_within_the_limits(ros, children, arm):
    states = arm
    first = move(ros, children, *LINE_START)        # PTP to the line's start
    assert first.returncode == 0, first.stderr()
    begin = len(states)
    lin = move(ros, children, *LINE_END, '--linear', '--json')
    assert lin.returncode == 0, lin.stderr()
    answer = json.loads(lin.stdout())
    assert answer['success'] and answer['error'] == 'SUCCESS'
    assert 'tracking' in lin.stderr()                # feedback on stderr
    assert ros.spin_until(lambda: len(states) > begin + 1)
    moving = states[begin:]
    tool = tool_points(moving)
    assert line_distance(tool, LINE_START, LINE_END).max() <= LINE_TOLERANCE_M
    speeds = np.abs(joints(moving, 'velocity'))
    assert (speeds <= SPEED_MARGIN * np.array(ARM.velocity)).all(), speeds.max(axis=0)
    assert np.linalg.norm(tool[-1] - LINE_END) <= SETTLED_M
    assert answer['position_error'] <= SETTLED_M


@pytest.mark.ros
@pytest.mark.parametrize('target, reason', [
    ((0.25, 0.0, -0.05), 'ground'),                 # below the ground plane
    ((0.04, 0.0, 0.10), 'base_link'),               # the wrist folded into the base column
])
def test_a_colliding_target_is_refused_with_the_reason_and_the_arm_stays(
        ros, children, arm, target, reason):
    states = arm
    before = joints(states[-1:])[0]
    child = move(ros, children, *target)
    assert child.returncode == 1, child.stderr()
    assert 'COLLISION' in child.stderr() and reason in child.stderr()
    # Then WATCH_S of stream time after the refusal, the joints have not moved.
    refused = stamp_seconds(states[-1].header.stamp)
    assert ros.spin_until(lambda: stamp_seconds(states[-1].header.stamp) >= refused + WATCH_S)
    assert np.abs(joints(states[-1:])[0] - before).max() <= STILL_RAD


@pytest.mark.ros
def test_ctrl_c_cancels_the_goal_and_the_arm_stops_on_its_path(ros, children, arm):
    states = arm
    child = Child([INSTALL_LIB / 'arm-kinematics', 'move', '0.1', '0.25', '0.15',
                   '--velocity-scaling', '0.2'])
    children.append(child)
    assert ros.spin_until(lambda: 'tracking' in child.stderr(), MOVE_DEADLINE_S), child.stderr()
    child.process.send_signal(signal.SIGINT)
    assert ros.spin_until(lambda: not child.alive(), MOVE_DEADLINE_S), child.stderr()
    assert child.returncode == 130, child.stderr()
    assert 'CANCELED' in child.stderr()
    assert np.abs(joints(states[-1:], 'velocity')).max() < 1e-2     # at rest
    assert not math.isclose(tool_points(states[-1:])[0][1], 0.25,
                            abs_tol=1e-2)


@pytest.mark.parametrize('args', [
    ['0.3', '0', '0.1', '--velocity-scaling', '2'],
    ['0.3', '0', '0.1', '--acceleration-scaling', '0'],
    ['0.3', 'nan', '0.1'],
    ['0.3', '0', '0.1', '--pitch', 'inf'],
])
def test_bad_arguments_exit_2_naming_them(args, capsys):
    assert cli_main(['move', *args]) == 2
    assert 'must be' in capsys.readouterr().err
