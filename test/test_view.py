"""
The browser view (``arm-kinematics view``): its pure pieces and its command line.

The scene from the URDF, the camera, freshness, decimation, one IK call in flight; a taken
port exits 2, Ctrl-C exits 0. The tests in a real browser are in test/browser_view.py, run by
test/test_browser.py in a network namespace with only loopback (see there why).
"""

import math
import re
import signal
import socket
import time
import urllib.request

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_base_to_tool, quaternion_to_matrix
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.ros.child import Child
from arm_kinematics.view.scene import (
    ArmScene, DEFAULT_CAMERA, matrix_to_wxyz, project, SceneError)
from arm_kinematics.view.state import (
    estimates_table, Freshness, Latest, OneInFlight, Ticker)
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB

# The view's process talks DDS (make test-fast skips these).
pytestmark = pytest.mark.ros

ARM = default_config()
NAMES = list(ARM.joint_names)
CLI = str(INSTALL_LIB / 'arm-kinematics')
PAGE_SIZE = (1200, 800)      # the browser window [px], for the camera's framing


# --- the pure pieces ----------------------------------------------------------------------------

def test_the_scene_of_the_urdf_puts_tool0_where_fk_does():
    scene = ArmScene.from_urdf(arm_urdf(ARM))
    assert scene.joint_names == tuple(NAMES)
    assert scene.root == 'base_link' and 'tool0' in scene.links
    assert {s.kind for s in scene.shapes} == {'box'} and not scene.skipped
    rng = np.random.default_rng(3)
    for q in rng.uniform(-math.pi, math.pi, (50, 5)):
        np.testing.assert_allclose(scene.link_poses(q)['tool0'], fk_base_to_tool(q, ARM),
                                   atol=1e-12)


def test_a_bad_urdf_is_refused_with_the_reason():
    with pytest.raises(SceneError, match='not a URDF'):
        ArmScene.from_urdf('<robot name="x"><link name="a"></robot>')
    with pytest.raises(SceneError, match='exactly one root link'):
        ArmScene.from_urdf('<robot name="x"><link name="a"/><link name="b"/></robot>')
    with pytest.raises(ValueError, match='4 joint values for 5 joints'):
        ArmScene.from_urdf(arm_urdf(ARM)).link_poses([0.0] * 4)


def test_matrix_to_wxyz_round_trips_through_the_core_quaternion():
    rng = np.random.default_rng(4)
    for quaternion in rng.normal(size=(200, 4)):
        quaternion /= np.linalg.norm(quaternion)
        w, x, y, z = matrix_to_wxyz(quaternion_to_matrix(quaternion))
        back = quaternion_to_matrix((x, y, z, w))
        np.testing.assert_allclose(back, quaternion_to_matrix(quaternion), atol=1e-12)


def test_the_default_camera_frames_the_whole_workspace_left_of_the_panel():
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(2000, 3))
    reach = ARM.l1 + ARM.l2 + ARM.l3 + 2 * ARM.d1
    points = (0.0, 0.0, ARM.l0) + reach * directions / np.linalg.norm(directions, axis=1)[:, None]
    pixels, depth = project(DEFAULT_CAMERA, points, *PAGE_SIZE)
    assert (depth > 0).all()
    assert pixels[:, 0].min() > 0 and pixels[:, 0].max() < 860      # the panel starts at ~865
    assert pixels[:, 1].min() > 0 and pixels[:, 1].max() < PAGE_SIZE[1]
    centre, _ = project(DEFAULT_CAMERA, [DEFAULT_CAMERA.look_at], *PAGE_SIZE)
    np.testing.assert_allclose(centre[0], (600, 400), atol=1e-9)


def test_freshness_says_live_stale_or_never():
    fresh = Freshness('joint_states', stale_after_s=0.5)
    assert fresh.describe(0.0) == 'joint_states: none received yet' and fresh.is_stale(0.0)
    for i in range(100):                # 100 in the second after the first look
        fresh.seen(0.01 * i)
        fresh.update_rate(0.01 * i)
    assert fresh.describe(1.0) == 'joint_states: live, 100 Hz'
    assert fresh.describe(2.3) == 'joint_states: STALE, none for 1.3 s (the last one is shown)'
    with pytest.raises(ValueError):
        Freshness('x', 0.0)


def test_the_ticker_decimates_a_1khz_stream_to_the_display_rate():
    ticker = Ticker(30.0)
    due = 0
    for i in range(3000):               # 3 s of 1 kHz arrivals
        now = 1e-3 * i
        if ticker.due(now):
            due += 1
            ticker.frame(now)
    assert 89 <= due <= 91
    assert ticker.fps == pytest.approx(30.0, abs=1.0)
    assert not ticker.due(ticker.next_at - 1e-6) and ticker.due(ticker.next_at)
    ticker.idle(10.0)                   # nothing new for a window, then another: 0 fps
    ticker.idle(11.5)
    assert ticker.fps == 0.0


def test_one_in_flight_keeps_only_the_newest_waiting_request():
    gate = OneInFlight()
    assert gate.offer(1) == 1 and gate.busy
    assert gate.offer(2) is None and gate.offer(3) is None   # 2 is dropped, 3 waits
    assert gate.done() == 3 and gate.busy
    assert gate.done() is None and not gate.busy
    assert gate.offer(4) == 4


def test_latest_drops_older_values():
    latest = Latest()
    assert latest.get() == (0, None) and latest.newer(0) == (0, None)
    latest.put('a')
    latest.put('b')
    assert latest.newer(0) == (2, 'b') and latest.newer(2) == (2, None)
    assert latest.take() == 'b' and latest.take() is None


def test_the_estimates_table_writes_not_identified_as_n_a():
    row = {'joint_name': 'shoulder', 'inertia': 0.052051, 'damping': float('nan'),
           'gravity_cos': -0.882, 'gravity_sin': -0.0162, 'r2': 0.9991, 'samples': 1200}
    table = estimates_table('ls', [row])
    assert '| shoulder | 0.05205 | n/a | -0.882 | -0.0162 | 0.999 | 1200 |' in table


# --- the ROS side ---------------------------------------------------------------------------

def test_the_view_node_spins_in_its_session_thread_and_sends_a_move_as_a_trajectory(ros):
    """RosThread: a RosSession spun in a thread; a trajectory Move is one point at rest."""
    from arm_kinematics.core.names import NS_PER_S, TRAJECTORY_TOPIC
    from arm_kinematics.ros.common import COMMAND_QOS
    from arm_kinematics.view.ros_side import RosThread, TRAJECTORY_DURATION_S
    from trajectory_msgs.msg import JointTrajectory

    received = ros.collect(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    view = RosThread(ARM).start()
    try:
        publisher = view.node.trajectory_publisher
        assert ros.spin_until(lambda: publisher.get_subscription_count() > 0, DEADLINE_S)
        target = [0.1, -0.2, 0.3, -0.4, 0.5]
        view.node.command(target, 'trajectory')
        assert ros.spin_until(lambda: received, DEADLINE_S)
        assert view.alive() and view.error is None
    finally:
        view.stop()
    assert not view.alive() and view.error is None
    (message,) = received
    assert message.joint_names == NAMES
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (0, 0)   # start now
    (point,) = message.points
    assert list(point.positions) == target and list(point.velocities) == [0.0] * 5
    # The point's time_from_start: the move's length, as (sec, nanosec).
    whole, part = divmod(round(TRAJECTORY_DURATION_S * NS_PER_S), NS_PER_S)
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (whole, part)


# --- the command line ----------------------------------------------------------------------------

def test_view_with_bad_arguments_exits_2_with_the_reason():
    for arguments, reason in ((['--port', '70000'], '--port must be 0..65535'),
                              (['--fps', '0'], '--fps must be 1..120'),
                              # Not this machine's (TEST-NET-1: numeric, so no DNS query).
                              (['--host', '192.0.2.77'], '--host 192.0.2.77: cannot bind')):
        child = Child([CLI, 'view', *arguments])
        try:
            assert child.wait(DEADLINE_S), 'view did not exit'
            assert child.returncode == 2, child.stderr()
            assert reason in child.stderr() and 'Traceback' not in child.stderr()
        finally:
            child.close()


def test_view_on_a_taken_port_exits_2_and_never_moves():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        child = Child([CLI, 'view', '--port', str(port)])
        try:
            assert child.wait(DEADLINE_S), 'view did not exit'
            assert child.returncode == 2, child.stderr()
            assert f'port {port} on 127.0.0.1 is not free' in child.stderr()
            assert 'serving' not in child.stdout()
        finally:
            child.close()


def test_view_prints_its_url_and_ctrl_c_exits_0(capsys):
    child = Child([CLI, 'view', '--port', '0'])
    try:
        url = wait_for_url(child)
        assert url.startswith('http://127.0.0.1:')
        with urllib.request.urlopen(url, timeout=DEADLINE_S) as page:     # the client's page
            assert b'<html' in page.read(4096).lower()
        started = time.monotonic()
        code = child.stop(signal.SIGINT)
        seconds = time.monotonic() - started
        err = child.stderr()
    finally:
        child.close()
    assert code == 0, err
    assert 'Traceback' not in err
    with capsys.disabled():
        print(f'\n  view: Ctrl-C to exit {seconds:.2f} s')


def wait_for_url(child: Child) -> str:
    deadline = time.monotonic() + 3 * DEADLINE_S
    while time.monotonic() < deadline:
        found = re.search(r'serving (http://\S+/)', child.stdout())
        if found:
            return found.group(1)
        child.check_alive()
        time.sleep(0.05)
    raise AssertionError(f'view printed no URL: {child.stdout()!r} {child.stderr()!r}')
