"""
Load and faults, with every node in its own process: figures printed, answers checked.

Load (soak_load.py holds the machinery; ``make soak`` runs it longer): fk_node under 1 kHz of
joint states for 6 s, ik_node under 2000 requests from 4 client processes, 10 % bad.
Faults: ik_node frozen and killed mid-call (RosSession and ``arm-kinematics call-ik`` get a
timeout answer, not a hang); stamps and sim time jumping backwards; fk_node killed and started
again (poses resume, /diagnostics goes WARN when the input stops and OK when it returns).
The figures are printed, never asserted on: speed belongs in ``make bench``.
"""

import math
import os
import signal
import subprocess
import threading
import time
from typing import Any, Callable

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import JOINT_STATE_QOS
from arm_kinematics.ros.session import ClientTimeout, RosSession
from arm_kinematics_interfaces.srv import ComputeFK, SolveIK, SolvePoseIK
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, PoseStamped
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import DEADLINE_S, INSTALL_LIB
from sensor_msgs.msg import JointState
import soak_load

# Real nodes over DDS, and long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]

ARM = default_config()
NAMES = list(ARM.joint_names)
CLI = str(INSTALL_LIB / 'arm-kinematics')
GOOD = (0.25, 0.05, 0.05)
# Fast diagnostics for the fault tests: stale after 0.3 s, a report every 0.1 s.
FAST_DIAGNOSTICS = ('-p', 'stale_timeout:=0.3', '-p', 'diagnostics_period:=0.1')
# fk_node's 1 kHz stream, and its warm-up before the memory is watched [s].
FK_SECONDS, FK_WARMUP_S = 6.0, 2.0
# Room for every pose of a test: the probe never drops one itself.
DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)


def show(capsys, text: str) -> None:
    """Print figures to the terminal, past pytest's capture (they go into the closing note)."""
    with capsys.disabled():
        print('\n' + text)


def finishes(function: Callable[[], Any], within: float) -> Any:
    """Run ``function`` in a thread; fail if it has not returned after ``within`` s (a hang)."""
    outcome: dict = {}

    def run() -> None:
        try:
            outcome['value'] = function()
        except BaseException as error:   # noqa: B902 - handed back to the test
            outcome['error'] = error

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(within)
    assert not worker.is_alive(), f'{function} hung (no return after {within:g} s)'
    if 'error' in outcome:
        raise outcome['error']
    return outcome['value']


def ik_request(x, y, z):
    return SolveIK.Request(target=Point(x=float(x), y=float(y), z=float(z)))


def joint_state(q, stamp_ns):
    message = JointState(name=NAMES, position=[float(v) for v in q])
    message.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return message


# --- load ---------------------------------------------------------------------------------------

def test_fk_node_under_1khz_joint_states_for_6_s(capsys):
    """
    Count in vs out, latency and memory of fk_node at 1 kHz, on the reliable path.

    Memory: VmRSS may grow at most soak_load.RSS_TOLERANCE_KIB (2 MiB) over the 4 s (4000
    messages) after the 2 s warm-up, so a leak of 0.5 KiB a message (less than one Python
    PoseStamped) fails; make soak's 60 s hold it to 50 bytes a message.

    The reliable path is fk_node started with soak_load.RELIABLE_PATH, its QoS overrides
    (QoSOverridingOptions): joint_states taken reliable, and 1000 messages of history in that
    subscription and in ee_pose's writer, from a reliable publisher of the same depth. The
    reliability actually in force is read from the ROS graph and printed; on it, a lost
    message fails. (With the defaults, depth 100 in and 10 out, stalls of a process on this
    busy 2-core machine lost 17 to 972 messages in 10 000 even with a reliable subscription.)
    """
    figures = soak_load.fk_load(FK_SECONDS, rate=1000.0, warmup_s=FK_WARMUP_S)
    show(capsys, '[load] ' + figures.summary())
    assert figures.problems() == []
    # The QoS overrides took: fk_node's subscription is reliable, so problems() above held the
    # path to zero loss (on a best-effort one it would only report the loss).
    assert figures.subscription_reliability == 'RELIABLE'


def test_ik_node_under_2000_requests_from_4_clients_10_percent_bad(capsys):
    figures = soak_load.ik_load(2000, clients=4)     # make soak: 100 000
    show(capsys, '[load] ' + figures.summary())
    assert figures.problems() == []
    assert figures.bad == 200                        # every tenth
    assert set(figures.by_kind) == {'good', *soak_load.BAD_KINDS}


# --- a node killed mid-call ----------------------------------------------------------------

def test_rosclient_call_to_a_node_killed_mid_call_gets_a_timeout(children, capsys):
    node = Child.node('ik_node')
    children.append(node)
    with RosSession('fault_probe') as ros:
        client = ros.client(SolveIK, 'solve_ik')
        assert ros.call(client, ik_request(*GOOD), DEADLINE_S).success   # up and answering
        os.kill(node.pid, signal.SIGSTOP)          # frozen: the next request is not answered...
        killer = threading.Timer(0.5, node.kill)   # ...and it is kill -9'd while we wait
        killer.start()
        with pytest.raises(ClientTimeout, match='no answer from /?solve_ik within 1 s') as mid:
            finishes(lambda: ros.call(client, ik_request(*GOOD), 1.0), 1.0 + DEADLINE_S)
        killer.join()
        assert node.process.returncode == -signal.SIGKILL
        # And the next call to the dead node: a timeout again (its endpoints may still look
        # ready until their lease runs out, so either message).
        with pytest.raises(ClientTimeout, match='solve_ik (is not available|within)') as after:
            finishes(lambda: ros.call(client, ik_request(*GOOD), 0.5), 0.5 + DEADLINE_S)
    show(capsys, f'[faults] RosSession.call, ik_node frozen then kill -9 mid-call: '
         f'ClientTimeout "{mid.value}"; next call: "{after.value}"')


@pytest.mark.parametrize('fault', ['killed', 'frozen'])
def test_call_ik_to_a_killed_or_frozen_node_exits_1_with_a_clear_message(ros, children, fault,
                                                                         capsys):
    node = Child.node('ik_node')
    children.append(node)
    client = ros.node.create_client(SolveIK, 'solve_ik')
    assert ros.call(client, ik_request(*GOOD)).success
    if fault == 'killed':
        node.kill()
    else:
        os.kill(node.pid, signal.SIGSTOP)
    done = subprocess.run([CLI, 'call-ik', *map(str, GOOD), '--timeout', '1'],
                          capture_output=True, text=True, timeout=1 + 3 * DEADLINE_S)
    assert done.returncode == 1, done.stderr
    assert done.stderr.startswith('arm-kinematics call-ik: ')
    assert 'solve_ik' in done.stderr and ('is not available (waited 1 s)' in done.stderr
                                          or 'no answer from' in done.stderr), done.stderr
    assert 'Traceback' not in done.stderr
    show(capsys, f'[faults] call-ik --timeout 1 to an ik_node {fault}: exit {done.returncode}, '
         f'{done.stderr.strip()!r}')


# --- time jumps ----------------------------------------------------------------------------------

class FKProbe:
    """The probe's side of an fk_node process: joint states out, poses and diagnostics in."""

    def __init__(self, harness: RosSession) -> None:
        self.ros = harness
        self.poses = harness.collect(PoseStamped, 'ee_pose', DEEP_QOS)
        self.reports = harness.collect(DiagnosticArray, '/diagnostics', DEEP_QOS)
        self.publisher = harness.node.create_publisher(JointState, 'joint_states',
                                                       JOINT_STATE_QOS)

    def level(self):
        return self.reports[-1].status[0].level if self.reports else None

    def message(self) -> str:
        return self.reports[-1].status[0].message if self.reports else ''

    def send_and_wait(self, stamp_ns: int, q=(0.1, -0.2, 0.3, 0.4, 0.5)) -> PoseStamped:
        """Publish one joint state and return its pose (matched by stamp)."""
        seen = len(self.poses)

        def new_poses():
            return [p for p in self.poses[seen:]
                    if soak_load.stamp_ns_of(p.header.stamp) == stamp_ns]
        self.publisher.publish(joint_state(q, stamp_ns))
        assert self.ros.spin_until(new_poses), f'no pose for the joint state stamped {stamp_ns}'
        return new_poses()[0]

    def stream_until(self, predicate: Callable[[], bool], first_ns: int,
                     step_ns: int = 10**7) -> int:
        """Publish a joint state every 20 ms until ``predicate()``; returns the next stamp."""
        stamp = first_ns
        deadline = time.monotonic() + DEADLINE_S
        while not predicate():
            if time.monotonic() > deadline:
                pytest.fail('the condition never held while streaming joint states')
            self.publisher.publish(joint_state([0.0] * 5, stamp))
            stamp += step_ns
            self.ros.spin_for(0.02)
        return stamp

    def up(self) -> None:
        """Wait until fk_node is matched both ways and answering."""
        self.ros.wait_for_subscribers(self.publisher)
        assert self.ros.spin_until(lambda: self.reports), 'no /diagnostics from fk_node'
        assert self.ros.publish_until(self.publisher, joint_state([0.0] * 5, 1), lambda: (
            self.poses)), 'no pose from fk_node'


def test_stamps_going_backwards_keep_fk_node_publishing_and_diagnostics_alive(ros, children):
    node = Child.node('fk_node', *FAST_DIAGNOSTICS)
    children.append(node)
    probe = FKProbe(ros)
    probe.up()
    q = (0.3, -0.2, 0.5, 0.1, -0.4)
    expected = fk_position(q, ARM)
    # A bag played at t = 1000 s, then replayed from t = 5 s, then from t = 0: every message
    # gets its pose, stamped as it was.
    for first_s in (1000, 5, 0):
        for k in range(30):
            stamp = first_s * 10**9 + k * 10**7 + 1
            pose = probe.send_and_wait(stamp, q)
            p = pose.pose.position
            np.testing.assert_allclose((p.x, p.y, p.z), expected, atol=1e-12)
    assert probe.ros.spin_until(lambda: probe.level() == DiagnosticStatus.OK)
    assert 'receiving joint_states' in probe.message()
    # Diagnostics are not stuck: the input stops -> WARN, it returns with old stamps -> OK.
    assert probe.ros.spin_until(lambda: probe.level() == DiagnosticStatus.WARN)
    assert 'joint_states stale' in probe.message()
    probe.stream_until(lambda: probe.level() == DiagnosticStatus.OK, first_ns=3)
    assert node.alive(), node.stderr()
    assert node.stop() == 0 and 'Traceback' not in node.stderr(), node.stderr()


def test_sim_time_reset_keeps_both_nodes_answering(ros, children):
    """use_sim_time with /clock jumping from 1000 s back to 2 s: diagnostics and answers go on."""
    from rosgraph_msgs.msg import Clock
    fk = Child.node('fk_node', '-p', 'use_sim_time:=true', *FAST_DIAGNOSTICS)
    ik = Child.node('ik_node', '-p', 'use_sim_time:=true')
    children.extend((fk, ik))
    clock = ros.node.create_publisher(Clock, '/clock', 10)
    ros.wait_for_subscribers(clock, count=2)
    reports = ros.collect(DiagnosticArray, '/diagnostics', DEEP_QOS)
    fk_client = ros.node.create_client(ComputeFK, 'compute_fk')
    ik_client = ros.node.create_client(SolveIK, 'solve_ik')
    pose_client = ros.node.create_client(SolvePoseIK, 'solve_ik_pose')
    fk_request = ComputeFK.Request(joint_names=NAMES, positions=[0.0] * 5)
    pose_request = SolvePoseIK.Request()
    pose_request.target.pose.position = Point(x=GOOD[0], y=GOOD[1], z=GOOD[2])
    pose_request.target.pose.orientation.w = 1.0

    def tick_until(seconds: int, predicate: Callable[[], bool]) -> None:
        assert ros.publish_until(clock, Clock(clock=Time(sec=seconds)), predicate, period=0.05)

    for seconds in (1000, 2):       # forward, then reset backwards (sim restarted)
        tick_until(seconds, lambda: reports and reports[-1].header.stamp.sec == seconds)
        tick_until(seconds, lambda: ros.call(fk_client, fk_request).pose.header.stamp.sec == (
            seconds))
        # Each node hears /clock on its own: wait for ik_node too (its reached pose's stamp).
        tick_until(seconds, lambda: ros.call(pose_client, pose_request).reached.header.stamp
                   .sec == seconds)
        assert ros.call(ik_client, ik_request(*GOOD)).success
    count = len(reports)
    assert ros.spin_until(lambda: len(reports) > count + 3), 'diagnostics stopped'
    for child in (fk, ik):
        assert child.alive(), child.stderr()
        assert child.stop() == 0 and 'Traceback' not in child.stderr(), child.stderr()


# --- fk_node killed and started again ----------------------------------------------------------

def test_fk_node_killed_and_restarted_poses_resume_and_diagnostics_follow(ros, children):
    first = Child.node('fk_node', *FAST_DIAGNOSTICS)
    children.append(first)
    probe = FKProbe(ros)
    probe.up()
    stamp = probe.stream_until(lambda: probe.level() == DiagnosticStatus.OK, first_ns=10**9)
    assert 'receiving joint_states' in probe.message()
    # The input stops: WARN naming it; it returns: OK.
    assert ros.spin_until(lambda: probe.level() == DiagnosticStatus.WARN)
    assert 'joint_states stale' in probe.message()
    assert probe.reports[-1].status[0].name == 'fk_node: joint_states input'
    stamp = probe.stream_until(lambda: probe.level() == DiagnosticStatus.OK, first_ns=stamp)
    # kill -9: no more poses while we go on publishing.
    first.kill()
    count = len(probe.poses)
    for _ in range(25):
        stamp += 10**7
        probe.publisher.publish(joint_state([0.0] * 5, stamp))
        ros.spin_for(0.02)
    assert len(probe.poses) == count, 'poses from a killed fk_node'
    # Started again: the new process warns that nothing came yet, then poses resume and OK.
    second = Child.node('fk_node', *FAST_DIAGNOSTICS)
    children.append(second)
    reports_before = len(probe.reports)
    assert ros.spin_until(lambda: any(
        'no joint_states received yet' in r.status[0].message
        for r in probe.reports[reports_before:])), 'no WARN from the restarted fk_node'
    stamp = probe.stream_until(lambda: len(probe.poses) > count + 5, first_ns=stamp)
    probe.stream_until(lambda: probe.level() == DiagnosticStatus.OK, first_ns=stamp)
    resumed = probe.poses[-1]
    assert resumed.header.frame_id == 'base_link' and math.isclose(
        resumed.pose.position.x, 0.48, abs_tol=1e-12)
    assert second.stop() == 0 and 'Traceback' not in second.stderr(), second.stderr()
