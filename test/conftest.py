"""Test-session set-up, run before any test module (and so before rclpy) is imported."""

import os

import pytest

# A ROS domain of this session's own, so parallel runs on one machine do not see each other's
# nodes; discovery never leaves localhost.
os.environ['ROS_DOMAIN_ID'] = (
    os.environ.get('ARM_KINEMATICS_TEST_DOMAIN_ID') or str(10 + os.getpid() % 90))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def ros():
    """Yield a private ROS session (context, probe node ``ros.node``, executor), then close it."""
    from arm_kinematics.ros.session import RosSession

    session = RosSession('test_probe')
    yield session
    session.close()


@pytest.fixture
def children():
    """Start child processes through this list; each is killed at the end, pass or fail."""
    started: list = []
    yield started
    for child in started:
        child.close()
