"""
The browser view (``arm-kinematics view``): its pure pieces and its command line.

The scene from the URDF, the camera, freshness, decimation, one IK call in flight, the
planned path, one move_to goal at a time; over DDS with real nodes, waiting for solve_ik and
move_to, and a goal that replaces the running one; a taken port exits 2, Ctrl-C exits 0. The
tests in a real browser are in test/browser_view.py, run by test/test_browser.py in a network
namespace with only loopback (see there why).
"""

import math
import re
import signal
import socket
import time
import urllib.request

from arm_kinematics.core.config import default_config
from arm_kinematics.core.joint_state import select_positions
from arm_kinematics.core.kinematics import fk_base_to_tool, fk_position, quaternion_to_matrix
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.ros.child import Child
from arm_kinematics.view.scene import (
    ArmScene, DEFAULT_CAMERA, matrix_to_wxyz, PATH_STEP_RAD, PathError, planned_path, project,
    SceneError)
from arm_kinematics.view.state import (
    estimates_table, Freshness, IKRequest, Latest, MoveGate, MoveReport, MoveRequest,
    OneInFlight, Ticker)
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, start_mock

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


def test_the_planned_path_is_fk_of_the_points_from_where_the_arm_is():
    rng = np.random.default_rng(6)
    q_now = rng.uniform(-0.5, 0.5, 5)
    rows = q_now + np.linspace(0.0, 1.0, 50)[:, None] * rng.uniform(-0.4, 0.4, 5)  # dense
    order = [3, 0, 4, 1, 2]                           # the message's own joint order
    path = planned_path(ARM, [NAMES[i] for i in order], 12.5, np.linspace(0.0, 2.0, 50),
                        rows[:, order], q_now, 12.3)
    assert (path.start, path.end) == (12.5, 14.5)
    np.testing.assert_allclose(path.points[0], fk_position(q_now, ARM), atol=1e-12)
    np.testing.assert_allclose(path.points[-1], fk_position(rows[-1], ARM), atol=1e-12)
    for row in rows[::7]:                             # every point is on the drawn path
        assert np.linalg.norm(path.points - fk_position(row, ARM), axis=1).min() < 1e-12
    assert path.segments().shape == (len(path.points) - 1, 2, 3)
    assert path.describe(12.4) == f'planned path: {path.length:.3f} m in 2.00 s, starts in 0.10 s'
    assert path.describe(13.5) == f'planned path: {path.length:.3f} m in 2.00 s, 50% done'
    assert path.describe(14.5).endswith(', done')


def test_a_one_point_trajectory_is_drawn_filled_in_from_where_the_arm_is():
    q_now, q_end = np.zeros(5), np.array((1.0, -0.3, 0.5, 0.2, 0.0))
    path = planned_path(ARM, NAMES, 0.0, [2.0], [q_end], q_now, 7.0)   # stamp 0: start now
    assert (path.start, path.end) == (7.0, 9.0)
    steps = math.ceil(1.0 / PATH_STEP_RAD)            # the widest joint step, base 1 rad
    expected = [fk_position(f * q_end, ARM) for f in np.arange(steps + 1) / steps]
    np.testing.assert_allclose(path.points, expected, atol=1e-12)


@pytest.mark.parametrize('names, times, rows, reason', [
    (NAMES, [], [], 'no points'),
    (NAMES[:4], [1.0], [[0.0] * 4], 'point 0: .*wrist_roll'),
    (NAMES, [1.0, 0.5], [[0.0] * 5, [0.1] * 5], 'must not go back'),
    (NAMES, [1.0], [[0.0, math.nan, 0.0, 0.0, 0.0]], 'point 0'),
    (NAMES, [math.inf], [[0.0] * 5], 'finite'),
])
def test_a_trajectory_that_cannot_be_drawn_is_refused_naming_why(names, times, rows, reason):
    with pytest.raises(PathError, match=reason):
        planned_path(ARM, names, 0.0, times, rows, np.zeros(5), 0.0)


def test_the_move_gate_cancels_the_running_goal_and_sends_the_newest_after_it():
    first, second, third = (MoveRequest((0.2, 0.0, 0.1), 1.5, 0.0, serial=i) for i in range(3))
    gate = MoveGate()
    assert gate.offer(first) == ('send', first)
    assert gate.offer(second) is None                  # no handle yet: cancel once accepted
    assert gate.accepted() == ('cancel', None)
    assert gate.offer(third) is None                   # cancelling already; third replaces
    assert gate.ended() == ('send', third)             # the first ended (canceled)
    assert gate.accepted() is None and gate.state == MoveGate.ACTIVE
    assert gate.stop() == ('cancel', None) and gate.stop() is None
    assert gate.ended() is None and gate.state == MoveGate.IDLE
    assert gate.stop() is None                         # nothing to stop
    assert gate.offer(first) == ('send', first)
    assert gate.rejected() is None and gate.state == MoveGate.IDLE    # another client's


def test_a_move_report_says_the_outcome_with_the_codes_name():
    request = MoveRequest((0.25, 0.04, 0.05), 1.5, 0.0, 'LIN')
    assert MoveReport(request, 'moving', progress=0.42, tracking_error=3e-4).describe() == \
        'move_to: LIN to (0.250, 0.040, 0.050) m: **moving**, 42%, tracking error 0.30 mm'
    assert MoveReport(request, 'ended', success=True, position_error=2e-4,
                      duration=1.5).describe().endswith(
        '**reached**, position error 0.20 mm after 1.50 s')
    assert MoveReport(request, 'ended', code='COLLISION', message='wrist and ground').describe(
        ).endswith('**not reached**: COLLISION: wrist and ground')
    assert 'is motion_node running?' in MoveReport(request, 'unavailable').describe()


# --- the ROS side ---------------------------------------------------------------------------

def test_the_view_waits_for_solve_ik_and_move_to_then_works_when_they_appear(ros):
    """Opened before ik_node and motion_node: it says it waits, then answers, no new request."""
    from arm_kinematics.nodes.ik_node import IKNode
    from arm_kinematics.nodes.motion_node import MotionNode
    from arm_kinematics.view.ros_side import RosThread

    view = RosThread(ARM).start()
    try:
        node = view.node
        request = IKRequest((0.25, 0.04, 0.05), math.pi / 2, 0.0, None, 1)
        node.request_ik(request)
        assert ros.spin_until(lambda: node.ik_answers.count > 0, DEADLINE_S)
        waiting = node.ik_answers.get()[1]
        assert waiting.waiting and 'is ik_node running?' in waiting.message
        assert not waiting.ok and 'not reachable' not in waiting.reason()
        node.move_to(MoveRequest((0.25, 0.04, 0.05), math.pi / 2, 0.0))
        assert ros.spin_until(lambda: node.move_reports.count > 0, DEADLINE_S)
        assert node.move_reports.get()[1].phase == 'unavailable'
        ros.add_node(IKNode)
        assert ros.spin_until(lambda: node.ik_answers.get()[1].ok, 3 * DEADLINE_S), \
            node.ik_answers.get()[1]
        answer = node.ik_answers.get()[1]
        assert answer.request is request
        np.testing.assert_allclose(fk_position(answer.positions, ARM), request.target,
                                   atol=1e-9)
        assert node.ik_ready and not node.move_ready
        ros.add_node(MotionNode)
        assert ros.spin_until(lambda: node.move_ready, 3 * DEADLINE_S)
        assert view.alive() and view.error is None
    finally:
        view.stop()


def test_a_new_target_cancels_the_running_goal_and_follows_once_it_ended(ros):
    """Two move_to goals from the view: the first stops along its path, the second arrives."""
    from arm_kinematics.core.names import JOINT_STATES_TOPIC, TRAJECTORY_TOPIC
    from arm_kinematics.nodes.motion_node import MotionNode
    from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
    from arm_kinematics.view.ros_side import RosThread
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    start_mock(ros, **{'dynamics.model': 'rigid_body'})
    ros.add_node(MotionNode)
    trajectories = ros.collect(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    states = ros.collect(JointState, JOINT_STATES_TOPIC, JOINT_STATE_QOS)
    view = RosThread(ARM).start()
    try:
        node = view.node
        reports = []
        keep = node.move_reports.put
        node.move_reports.put = lambda report: (reports.append(report), keep(report))
        assert ros.spin_until(lambda: node.move_ready, 3 * DEADLINE_S)
        slow = MoveRequest((0.25, -0.10, 0.10), math.pi / 2, 0.0, 'PTP', 0.2, 1)
        node.move_to(slow)
        assert ros.spin_until(lambda: any(r.phase == 'moving' for r in reports), DEADLINE_S), \
            reports
        after = MoveRequest((0.22, 0.08, 0.12), math.pi / 2, 0.0, 'PTP', 1.0, 2)
        node.move_to(after)
        assert ros.spin_until(lambda: reports[-1].phase == 'ended' and
                              reports[-1].request is after, 6 * DEADLINE_S), reports
        assert view.alive() and view.error is None
    finally:
        view.stop()
    ended = [r for r in reports if r.phase == 'ended']
    assert [r.request for r in ended] == [slow, after], reports
    assert ended[0].code == 'CANCELED' and not ended[0].success, ended[0]
    assert ended[1].success, ended[1]
    assert any(r.phase == 'replaced' for r in reports)
    assert not any(r.phase == 'rejected' for r in reports)
    # Three trajectories: the first plan, its stop along the path, the second plan.
    assert len(trajectories) == 3
    last = trajectories[-1]
    end = select_positions(last.joint_names, last.points[-1].positions, NAMES)
    np.testing.assert_allclose(fk_position(end, ARM), after.target, atol=1e-6)
    q = [states[-1].position[states[-1].name.index(n)] for n in NAMES]
    assert math.dist(fk_position(q, ARM), after.target) <= 1e-3


def test_the_view_node_spins_in_its_session_thread_and_commands_the_sliders_positions(ros):
    """RosThread: a RosSession spun in a thread; the joint sliders send a position step."""
    from arm_kinematics.core.names import POSITION_COMMAND_TOPIC
    from arm_kinematics.ros.common import COMMAND_QOS
    from arm_kinematics.view.ros_side import RosThread
    from std_msgs.msg import Float64MultiArray

    received = ros.collect(Float64MultiArray, POSITION_COMMAND_TOPIC, COMMAND_QOS)
    view = RosThread(ARM).start()
    try:
        publisher = view.node.command_publisher
        assert ros.spin_until(lambda: publisher.get_subscription_count() > 0, DEADLINE_S)
        target = [0.1, -0.2, 0.3, -0.4, 0.5]
        view.node.command(target)
        assert ros.spin_until(lambda: received, DEADLINE_S)
        assert view.alive() and view.error is None
    finally:
        view.stop()
    assert not view.alive() and view.error is None
    (message,) = received
    assert list(message.data) == target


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
