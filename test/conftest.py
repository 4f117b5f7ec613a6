"""Test-session set-up, run before any test module (and so before rclpy) is imported."""

import os
import sys

import pytest

# A ROS domain of this session's own, so parallel runs on one machine do not see each other's
# nodes; discovery never leaves localhost.
os.environ['ROS_DOMAIN_ID'] = (
    os.environ.get('ARM_KINEMATICS_TEST_DOMAIN_ID') or str(10 + os.getpid() % 90))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

# The node tests host mock_hardware (at 10x real time) and sysid_node in this one process, so
# the executor's thread is often CPU-bound. sysid_node fits in worker threads, and each numpy
# call there gives up the GIL and then waits up to the switch interval (5 ms by default) to get
# it back: a fit of 0.1 s of CPU took 5 s (a sysid/fit call timed out) and a 3 s test 40-80 s.
# Every node runs in a process of its own outside the tests, its executor mostly idle in rcl.
sys.setswitchinterval(0.0005)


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
