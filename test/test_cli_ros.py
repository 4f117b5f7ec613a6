"""arm-kinematics call-ik / echo-pose against running nodes, as separate processes."""

import json
import subprocess

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import JOINT_STATE_QOS
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB
from sensor_msgs.msg import JointState

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
CLI = str(INSTALL_LIB / 'arm-kinematics')


def cli(*args, wait=DEADLINE_S):
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True, timeout=wait)


def test_call_ik_answers_from_the_running_node():
    node = Child.node('ik_node')
    try:
        done = cli('call-ik', 0.25, 0.05, 0.05, '--json', '--timeout', DEADLINE_S,
                   wait=2 * DEADLINE_S)
        unreachable = cli('call-ik', 0.9, 0.0, 0.0, '--timeout', DEADLINE_S, wait=2 * DEADLINE_S)
        every = cli('call-ik', 0.25, 0.05, 0.05, '--all', '--json', '--timeout', DEADLINE_S,
                    wait=2 * DEADLINE_S)
        listed = cli('call-ik', 0.25, 0.05, 0.05, '--all', '--timeout', DEADLINE_S,
                     wait=2 * DEADLINE_S)
    finally:
        node.stop()
    assert done.returncode == 0, done.stderr
    answer = json.loads(done.stdout)
    assert answer['success'] and answer['status'] == 'SUCCESS'
    np.testing.assert_allclose(fk_position(answer['positions'], ARM), [0.25, 0.05, 0.05],
                               atol=1e-9)
    assert unreachable.returncode == 1 and 'OUT_OF_REACH' in unreachable.stderr
    assert answer['alternatives'] == []                  # only the chosen one unless --all
    branches = json.loads(every.stdout)['alternatives']
    assert len(branches) > 1 and branches[0] == answer['positions']
    for q in branches:
        np.testing.assert_allclose(fk_position(q, ARM), [0.25, 0.05, 0.05], atol=1e-9)
    assert listed.stdout.count('alternative ') == len(branches) - 1


def test_call_ik_without_a_node_times_out_with_a_message():
    done = cli('call-ik', 0.25, 0.0, 0.05, '--service', 'no_such_service', '--timeout', 0.5)
    assert done.returncode == 1
    assert 'no_such_service is not available (waited 0.5 s)' in done.stderr
    assert cli('call-ik', 0.25, 0.0, 0.05, '--timeout', 0).returncode == 2


def test_echo_pose_prints_the_poses_fk_node_publishes(ros, children):
    node = Child.node('fk_node')
    echo = Child([CLI, 'echo-pose', '--count', '2', '--json'])
    children.append(echo)              # killed and closed at the end, pass or fail
    try:
        publisher = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
        state = JointState(name=list(ARM.joint_names), position=[0.1, -0.2, 0.3, 0.4, 0.5])
        assert ros.publish_until(publisher, state, lambda: not echo.alive()), echo.stderr()
        assert echo.wait(DEADLINE_S)
    finally:
        node.stop()
    assert echo.returncode == 0, echo.stderr()
    lines = [json.loads(line) for line in echo.stdout().splitlines()]
    assert len(lines) == 2 and lines[0]['frame_id'] == 'base_link'
    position = [lines[0]['position'][k] for k in 'xyz']
    np.testing.assert_allclose(position, fk_position(state.position, ARM), atol=1e-12)


def test_echo_pose_gives_up_after_its_timeout():
    done = cli('echo-pose', '--topic', 'nobody_publishes', '--timeout', 0.3)
    assert done.returncode == 1 and 'no pose on nobody_publishes within 0.3 s' in done.stderr


def test_mock_params_prints_the_running_mocks_truth():
    from arm_kinematics.dynamics.per_joint import load_dynamics
    node = Child.node('mock_hardware', '-p', 'dynamics.damping:=[0.05, 0.09, 0.04, 0.01, 0.005]')
    try:
        done = cli('mock-params', '--json', '--timeout', DEADLINE_S, wait=2 * DEADLINE_S)
    finally:
        node.stop()
    assert done.returncode == 0, done.stderr
    answer = json.loads(done.stdout)
    assert answer['damping'] == [0.05, 0.09, 0.04, 0.01, 0.005]   # the node's, overrides included
    assert answer['inertia'] == list(load_dynamics().inertia)
    text = cli('mock-params', '--from-file')
    assert text.returncode == 0 and 'shoulder' in text.stdout and '0.882' in text.stdout
    absent = cli('mock-params', '--node', '/no_such_mock', '--timeout', 0.5)
    assert absent.returncode == 1 and '/no_such_mock is not running' in absent.stderr
