"""
Load on fk_node and ik_node over real DDS: the figures behind test_load.py and ``make soak``.

Each node runs as its own process from its installed entry point (as ``ros2 run`` starts it);
so does every load generator, so the node competes for the CPU as it would on a robot.

* fk_node: a child publishes ``joint_states`` at ``rate`` Hz (paced: each message is sent when
  due), reliable, as ros2_control's joint_state_broadcaster publishes. The reliable path is
  fk_node started with RELIABLE_PATH, its QoS overrides (rclpy's QoSOverridingOptions): the
  subscription reliable instead of best effort, and PATH_DEPTH messages of history in it and
  in ee_pose's writer; this process subscribes ``ee_pose`` reliable with room for SINK_DEPTH
  poses. With fk_node's default QoS (best effort, depth 100 in; depth 10 out) nothing is
  promised and the loss is only reported. Each message's stamp is its sending time
  (CLOCK_MONOTONIC, one clock for every process on the machine) and its joint positions are a
  function of the stamp: every pose is matched to its message and checked against the core's
  FK, and its latency is receipt minus stamp (two hops and both processes' rclpy). Counted:
  in (sent after warm-up), taken by fk_node (its own count on /diagnostics) and out (distinct
  stamps received). The node's VmRSS (/proc/<pid>/status) is sampled every RSS_PERIOD_S;
  growth is the largest sample after ``warmup_s`` minus the one at ``warmup_s``.
* ik_node: ``clients`` child processes, each with its own rclpy context, node and executor
  (arm_kinematics.ros.session.RosSession), start together (a stdin barrier) and make sequential
  ``solve_ik`` calls; every ``BAD_EVERY``-th request is bad (a NaN target, an infinite pitch,
  out of reach, inside the offset cylinder, a seed missing joints, of mismatched lengths, of
  unknown joints only, or with a NaN), each with the error code it must get. Good requests are
  reachable tool-down targets and their solution is checked by FK. The node's process must be
  alive throughout and answer once more at the end.

Run alone (``make soak``)::

    python test/soak_load.py [--fk-seconds 60] [--ik-requests 100000] [--clients 4]

It prints the figures and exits 1 when a check fails. The subcommands ``publish`` and
``ik-client`` are the children. Every wait has a deadline; children get SIGKILL if this
process dies (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Callable, Optional, Sequence

from arm_kinematics.bringup import NODES
from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_base_to_tool_batch, fk_position
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.session import RosSession
import numpy as np
from ros_harness import DEADLINE_S

ARM = default_config()
NAMES = list(ARM.joint_names)
# The pose sink's history: far more than can pile up between two spins [messages].
SINK_DEPTH = 5000
# Seconds between two VmRSS samples of a node.
RSS_PERIOD_S = 0.25
# Allowed VmRSS growth of a node after warm-up [KiB] (runs here grew 0 to 128 KiB).
RSS_TOLERANCE_KIB = 2048
# After the publisher stops, wait this long without a new pose before counting [s].
DRAIN_S = 1.0
# Every BAD_EVERY-th IK request is a bad one (10 %).
BAD_EVERY = 10
# A good IK answer must reach its target within this [m].
IK_POSITION_TOLERANCE_M = 1e-9
# Deadline of one IK call (waiting for the service included) [s].
IK_CALL_TIMEOUT_S = 10.0
# History of each load client's response reader. With the services default (10), 4 clients
# lost 1 to 6 answers in 10 000 calls here that ik_node had all served (a counting copy of it
# said so); 1 client lost none, and with 1000 none were lost. That fits rmw_fastrtps handing
# every client of a service every answer, each dropping the others' only as it takes them:
# a client 10 answers behind loses its own.
CLIENT_DEPTH = 1000
# The services default, for the soak's figure of what RosSession as it is loses.
SERVICES_DEFAULT_DEPTH = 10
# Wall-clock allowance per IK request, on top of DEADLINE_S, for a whole run [s].
IK_RUN_ALLOWANCE_S = 0.02
# The reliable path, by fk_node's QoS overrides: joint_states taken reliable, and room for
# PATH_DEPTH messages in the subscription and in ee_pose's writer (the defaults, 100 and 10,
# hold 100 ms and 10 ms at 1 kHz: a longer stall of a process on a busy machine loses
# messages even on reliable hops). The publisher offers the same depth.
PATH_DEPTH = 1000
RELIABLE_PATH = (
    '-p', 'qos_overrides./joint_states.subscription.reliability:=reliable',
    '-p', f'qos_overrides./joint_states.subscription.depth:={PATH_DEPTH}',
    '-p', f'qos_overrides./ee_pose.publisher.depth:={PATH_DEPTH}')
# fk_node's /diagnostics period in the load runs (its count of joint states taken) [s].
LOAD_DIAGNOSTICS = ('-p', 'diagnostics_period:=0.25')


def script(*args: str, stdin: bool = False, env: Optional[dict] = None,
           prefix: Sequence[str] = ()) -> Child:
    """Start this file with a subcommand, in this interpreter, as a child."""
    return Child([*prefix, sys.executable, os.path.abspath(__file__), *args], env=env,
                 stdin=stdin, label=args[0])


def vm_rss_kib(pid: int) -> Optional[int]:
    """Resident set size of a process [KiB], from /proc/<pid>/status; None once it is gone."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def percentiles(values: Sequence[float]) -> tuple[float, float]:
    """p50 and p99 of ``values`` (nan, nan when empty)."""
    if not len(values):
        return math.nan, math.nan
    p50, p99 = np.percentile(np.asarray(values, dtype=float), [50, 99])
    return float(p50), float(p99)


def subscription_reliability(harness: RosSession, topic: str, node_name: str) -> str:
    """Reliability (RELIABLE / BEST_EFFORT) of ``node_name``'s subscription of ``topic``."""
    from rclpy.qos import ReliabilityPolicy

    found: list = []

    def look() -> bool:
        found[:] = [info for info in harness.node.get_subscriptions_info_by_topic(topic)
                    if info.node_name == node_name]
        return bool(found)

    if not harness.spin_until(look):
        return 'NOT_FOUND'
    return ReliabilityPolicy(found[0].qos_profile.reliability).name


# --- fk_node ----------------------------------------------------------------------------------

# Joint positions [rad] of ``publish --fixed``.
FIXED_Q = [0.1, -0.2, 0.3, 0.4, 0.5]


def joint_positions_for(stamp_ns: int) -> list[float]:
    """Joint positions (5,) [rad] sent with the message stamped ``stamp_ns``: any in ±π."""
    t = (stamp_ns % 1_000_000_007) * 1e-9
    return [math.pi * math.sin(t * (j + 1.3) * 997.0) for j in range(5)]


def stamp_ns_of(stamp) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@dataclasses.dataclass
class FKLoad:
    """Figures of one fk_node load run."""

    rate_hz: float
    seconds: float
    publisher_reliability: str
    node_args: tuple = ()
    subscription_reliability: str = ''
    achieved_rate_hz: float = 0.0
    sent: int = 0
    received: int = 0
    taken_by_node: int = -1   # fk_node's own count (its /diagnostics), warm-up excluded
    duplicates: int = 0
    out_of_order: int = 0
    wrong_poses: int = 0
    latencies_ms: list = dataclasses.field(default_factory=list)
    rss_kib: list = dataclasses.field(default_factory=list)   # (seconds since start, KiB)
    warmup_s: float = 0.0
    node_alive: bool = True
    node_stderr: str = ''

    @property
    def lost(self) -> int:
        """Return messages sent minus distinct poses received."""
        return self.sent - self.received

    @property
    def rss_growth_kib(self) -> int:
        """Largest VmRSS after warm-up minus VmRSS at warm-up [KiB]."""
        after = [kib for t, kib in self.rss_kib if t >= self.warmup_s]
        return max(after) - after[0] if after else 0

    def summary(self) -> str:
        """One paragraph of figures."""
        p50, p99 = percentiles(self.latencies_ms)
        rss = [kib for _, kib in self.rss_kib]
        loss = 100.0 * self.lost / self.sent if self.sent else math.nan
        return (
            f'fk_node, joint_states at {self.rate_hz:g} Hz for {self.seconds:g} s '
            f'(achieved {self.achieved_rate_hz:.1f} Hz), publisher {self.publisher_reliability}, '
            f'fk_node subscription {self.subscription_reliability}, ee_pose reliable; '
            f'fk_node args {" ".join(self.node_args) or "none"}:\n'
            f'  in {self.sent}, taken by fk_node {self.taken_by_node}, out {self.received}, '
            f'lost {self.lost} ({loss:.3f} %), '
            f'duplicates {self.duplicates}, out of order {self.out_of_order}, wrong poses '
            f'{self.wrong_poses}\n'
            f'  latency joint_states -> ee_pose p50 {p50:.3f} ms, p99 {p99:.3f} ms, '
            f'max {max(self.latencies_ms, default=math.nan):.3f} ms\n'
            f'  VmRSS {rss[0] if rss else 0} KiB at start, growth after {self.warmup_s:g} s '
            f'warm-up {self.rss_growth_kib} KiB (tolerance {RSS_TOLERANCE_KIB} KiB), '
            f'{len(rss)} samples')

    def problems(self) -> list[str]:
        """List what failed; loss counts only where every hop is reliable."""
        found = []
        if not self.node_alive:
            found.append(f'fk_node died: {self.node_stderr[-2000:]}')
        if self.sent == 0 or self.received == 0:
            found.append(f'nothing went through: sent {self.sent}, received {self.received}')
        if self.duplicates or self.wrong_poses or self.received > self.sent:
            found.append(f'{self.duplicates} duplicate and {self.wrong_poses} wrong poses, '
                         f'{self.received} received of {self.sent} sent')
        reliable = self.subscription_reliability == 'RELIABLE' and (
            self.publisher_reliability.startswith('reliable'))
        if reliable and self.lost:
            found.append(f'{self.lost} of {self.sent} messages lost on the reliable path')
        if self.rss_growth_kib > RSS_TOLERANCE_KIB:
            found.append(f'VmRSS grew {self.rss_growth_kib} KiB after warm-up '
                         f'(tolerance {RSS_TOLERANCE_KIB} KiB): {self.rss_kib}')
        return found


class PoseSink:
    """Collects ee_pose: distinct stamps, order, latency, and each pose checked by FK."""

    def __init__(self) -> None:
        self.stamps: set = set()
        self.warmup = 0
        self.duplicates = 0
        self.out_of_order = 0
        self.wrong = 0
        self.latencies_ms: list = []
        self.last_ns = 0

    def on_pose(self, message) -> None:
        now = time.monotonic_ns()
        ns = stamp_ns_of(message.header.stamp)
        if message.header.stamp.sec == 0:     # warm-up messages, sent before the count starts
            self.warmup += 1
            return
        if ns in self.stamps:
            self.duplicates += 1
            return
        self.stamps.add(ns)
        if ns < self.last_ns:
            self.out_of_order += 1
        self.last_ns = max(self.last_ns, ns)
        self.latencies_ms.append((now - ns) * 1e-6)
        p = message.pose.position
        expected = fk_position(joint_positions_for(ns), ARM)
        if np.max(np.abs(expected - (p.x, p.y, p.z))) > 1e-9:
            self.wrong += 1


def fk_load(seconds: float, rate: float = 1000.0, warmup_s: Optional[float] = None,
            reliability: str = 'reliable',
            node_args: Sequence[str] = RELIABLE_PATH, depth: int = PATH_DEPTH) -> FKLoad:
    """
    Run fk_node under ``rate`` Hz of joint states for ``seconds`` and return the figures.

    ``node_args`` are fk_node's ROS arguments (QoS overrides); ``reliability`` and ``depth``
    the publisher's QoS.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    figures = FKLoad(rate, seconds, f'{reliability} depth {depth}', tuple(node_args),
                     warmup_s=min(3.0, seconds / 3) if warmup_s is None else warmup_s)
    node = Child.node('fk_node', *node_args, *LOAD_DIAGNOSTICS)
    harness = RosSession('test_probe')
    publisher = None
    try:
        sink = PoseSink()
        reports = harness.collect(DiagnosticArray, '/diagnostics')
        subscription = harness.node.create_subscription(
            PoseStamped, 'ee_pose', sink.on_pose,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SINK_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE))
        if not harness.spin_until(lambda: subscription.get_publisher_count() >= 1):
            raise RuntimeError(f'fk_node did not come up: {node.stderr()[-2000:]}')
        figures.subscription_reliability = subscription_reliability(
            harness, '/joint_states', 'fk_node')
        publisher = script('publish', '--rate', str(rate), '--seconds', str(seconds),
                           '--reliability', reliability, '--depth', str(depth),
                           stdin=True)
        # Warm-up messages (stamp sec 0) until one pose is back: the whole path is matched.
        if not harness.spin_until(lambda: sink.warmup > 0 or not publisher.alive()):
            raise RuntimeError(f'no pose for the warm-up messages: {publisher.stderr()[-2000:]}')
        publisher.process.stdin.write('go\n')
        publisher.process.stdin.flush()
        start = time.monotonic()
        deadline = start + seconds + 3 * DEADLINE_S
        next_sample = start
        last_count, last_change = 0, start
        while time.monotonic() < deadline:
            harness.executor.spin_once(timeout_sec=0.02)
            now = time.monotonic()
            if now >= next_sample:
                kib = vm_rss_kib(node.pid)
                if kib is not None:
                    figures.rss_kib.append((round(now - start, 3), kib))
                next_sample = now + RSS_PERIOD_S
            if len(sink.stamps) != last_count:
                last_count, last_change = len(sink.stamps), now
            if not node.alive():
                break
            if not publisher.alive() and now - last_change > DRAIN_S:
                break
        publisher.wait(DEADLINE_S)
        # fk_node's own count, from a report made after the last pose came.
        seen = len(reports)
        if harness.spin_until(lambda: len(reports) > seen + 1):
            values = {kv.key: kv.value for kv in reports[-1].status[0].values}
            figures.taken_by_node = int(values['received']) - sink.warmup
        report = json.loads(publisher.stdout().strip().splitlines()[-1])
        figures.sent = report['sent']
        figures.achieved_rate_hz = report['rate_hz']
        figures.received = len(sink.stamps)
        figures.duplicates, figures.out_of_order = sink.duplicates, sink.out_of_order
        figures.wrong_poses = sink.wrong
        figures.latencies_ms = sink.latencies_ms
        figures.node_alive = node.alive()
    finally:
        if publisher is not None:
            publisher.kill()
        harness.close()
        node.stop()
        figures.node_stderr = node.stderr()
    return figures


def publish_main(args: argparse.Namespace) -> int:
    """Child: publish joint_states at args.rate Hz for args.seconds s (after 'go' on stdin)."""
    from builtin_interfaces.msg import Time
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    go = threading.Event()
    if args.no_barrier:
        go.set()
    else:
        threading.Thread(target=lambda: (sys.stdin.readline(), go.set()), daemon=True).start()
    reliability = (ReliabilityPolicy.RELIABLE if args.reliability == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=args.depth, reliability=reliability)
    with RosSession('load_joint_state_publisher') as ros:
        publisher = ros.node.create_publisher(JointState, 'joint_states', qos)
        if not ros.spin_until(lambda: publisher.get_subscription_count() >= 1, args.wait):
            print('publish: nobody subscribed to joint_states', file=sys.stderr)
            return 1
        warmup = 0
        deadline = time.monotonic() + DEADLINE_S
        while not go.wait(0.01):            # warm-up messages until the parent says go
            if time.monotonic() > deadline:
                print('publish: no go from the parent', file=sys.stderr)
                return 1
            warmup += 1
            message = JointState(name=NAMES, position=[0.0] * 5)
            message.header.stamp = Time(sec=0, nanosec=warmup)
            publisher.publish(message)
        print('publishing', flush=True)
        period_ns = int(1e9 / args.rate)
        start = time.monotonic_ns()
        end = start + int(args.seconds * 1e9)
        sent = 0
        due = start
        while due < end:
            now = time.monotonic_ns()
            if now < due:
                time.sleep(min(due - now, 500_000) * 1e-9)
                continue
            positions = FIXED_Q if args.fixed else joint_positions_for(now)
            message = JointState(name=NAMES, position=positions)
            message.header.stamp = Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)
            publisher.publish(message)
            sent += 1
            due += period_ns
        elapsed = (time.monotonic_ns() - start) * 1e-9
        # Give reliable writers time to deliver the tail before the process goes.
        ros.spin_until(lambda: False, 0.5)
    print(json.dumps({'sent': sent, 'rate_hz': sent / elapsed}), flush=True)
    return 0


# --- ik_node ----------------------------------------------------------------------------------

# Bad requests: kind -> error code name it must get.
BAD_KINDS = {
    'nan_target': 'NOT_FINITE',
    'inf_pitch': 'NOT_FINITE',
    'out_of_reach': 'OUT_OF_REACH',
    'inside_offset_cylinder': 'INSIDE_OFFSET_CYLINDER',
    'seed_missing_joints': 'INVALID_SEED',
    'seed_lengths_differ': 'INVALID_SEED',
    'seed_unknown_joints': 'INVALID_SEED',
    'seed_nan': 'NOT_FINITE',
}


def reachable_targets(count: int, seed: int) -> np.ndarray:
    """
    Tool positions (count, 3) [m] the arm reaches tool-down (pitch π/2, roll 0), collision-free.

    Each is the tool point of a configuration that collides with nothing (ik_node's default
    bodies), so ik_node has a free solution to answer; about half of all tool-down
    configurations collide (mostly with the ground) and are drawn again.
    """
    from arm_kinematics.motion.collision import CollisionModel

    model = CollisionModel(ARM)
    rng = np.random.default_rng(seed)
    kept: list = []
    while len(kept) < count:
        q = rng.uniform(-math.pi, math.pi, (count, 5))
        q[:, 3] = math.pi / 2 - q[:, 1] - q[:, 2]
        q[:, 4] = 0.0
        kept.extend(row for row in q if model.collides(row) is None)
    return fk_base_to_tool_batch(np.array(kept[:count]), ARM)[:, :3, 3]


def ik_requests(count: int, seed: int) -> list:
    """(kind, SolveIK.Request, expected code name, target) ×count; every BAD_EVERY-th bad."""
    from arm_kinematics_interfaces.srv import SolveIK
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import JointState

    kinds = list(BAD_KINDS)
    targets = reachable_targets(count, seed)
    out = []
    for i, (x, y, z) in enumerate(targets.tolist()):
        request = SolveIK.Request(target=Point(x=x, y=y, z=z))
        kind, code = 'good', 'SUCCESS'
        if i % BAD_EVERY == BAD_EVERY - 1:
            kind = kinds[(i // BAD_EVERY + seed) % len(kinds)]
            code = BAD_KINDS[kind]
            if kind == 'nan_target':
                request.target.y = math.nan
            elif kind == 'inf_pitch':
                request.pitch = -math.inf
            elif kind == 'out_of_reach':
                request.target = Point(x=1.0 + x, y=y, z=z)
            elif kind == 'inside_offset_cylinder':
                request.target = Point(x=0.0, y=0.01, z=z)
            elif kind == 'seed_missing_joints':
                request.seed = JointState(name=NAMES[:3], position=[0.0] * 3)
            elif kind == 'seed_lengths_differ':
                request.seed = JointState(name=NAMES, position=[0.0] * 4)
            elif kind == 'seed_unknown_joints':
                request.seed = JointState(name=['a', 'b'], position=[0.0, 1.0])
            elif kind == 'seed_nan':
                request.seed = JointState(name=NAMES, position=[0.0, 0.0, math.nan, 0.0, 0.0])
        out.append((kind, request, code, (x, y, z)))
    return out


def check_ik_answer(kind: str, code_name: str, target, response) -> Optional[str]:
    """Return why an answer is wrong, or None."""
    from arm_kinematics_interfaces.srv import SolveIK

    code = getattr(SolveIK.Response, code_name)
    if response.error_code != code:
        return (f'{kind}: error_code {response.error_code}, expected {code} ({code_name}); '
                f'message {response.message!r}')
    if kind == 'good':
        if not response.success:
            return f'good target {target} failed: {response.message!r}'
        error = float(np.max(np.abs(fk_position(response.positions, ARM) - target)))
        if error > IK_POSITION_TOLERANCE_M:
            return f'good target {target}: the solution misses it by {error:.3g} m'
        return None
    if response.success or not response.message:
        return f'{kind}: success {response.success}, message {response.message!r}'
    return None


def ik_client_main(args: argparse.Namespace) -> int:
    """Child: say ready, wait for 'go' on stdin, make the calls, print a JSON summary."""
    from arm_kinematics.ros.session import ClientTimeout
    from arm_kinematics_interfaces.srv import SolveIK
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    requests = ik_requests(args.requests, seed=1000 + args.index)
    by_kind: dict = {}
    wrong: list = []
    lost: list = []
    latencies: list = []
    timeouts = 0
    consecutive_timeouts = 0
    with RosSession(f'ik_load_client_{args.index}') as ros:
        client = ros.node.create_client(
            SolveIK, 'solve_ik', qos_profile=QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=args.depth,
                reliability=ReliabilityPolicy.RELIABLE))
        try:        # ik_node may be starting beside this process (the stop trials)
            ros.call(client, requests[0][1], START_TIMEOUT_S)
        except ClientTimeout as error:
            print(json.dumps({'error': str(error)}), flush=True)
            return 1
        print('ready', flush=True)
        sys.stdin.readline()
        for kind, request, code_name, target in requests:
            start = time.perf_counter()
            try:
                response = ros.call(client, request, IK_CALL_TIMEOUT_S)
            except ClientTimeout as error:
                lost.append(f'{kind} request {len(latencies) + timeouts}: {error}')
                timeouts += 1
                consecutive_timeouts += 1
                if consecutive_timeouts >= 3:
                    break
                continue
            consecutive_timeouts = 0
            latencies.append((time.perf_counter() - start) * 1e3)
            by_kind[kind] = by_kind.get(kind, 0) + 1
            problem = check_ik_answer(kind, code_name, target, response)
            if problem is not None:
                wrong.append(problem)
    print(json.dumps({'requests': len(requests), 'answered': len(latencies),
                      'timeouts': timeouts, 'lost': lost[:20], 'by_kind': by_kind,
                      'wrong': wrong[:20],
                      'wrong_count': len(wrong), 'latencies_ms': latencies}), flush=True)
    return 0


@dataclasses.dataclass
class IKLoad:
    """Figures of one ik_node load run."""

    requests: int
    clients: int
    client_depth: int
    answered: int = 0
    timeouts: int = 0
    lost: list = dataclasses.field(default_factory=list)
    by_kind: dict = dataclasses.field(default_factory=dict)
    wrong: list = dataclasses.field(default_factory=list)
    wrong_count: int = 0
    latencies_ms: list = dataclasses.field(default_factory=list)
    seconds: float = 0.0
    rss_kib: list = dataclasses.field(default_factory=list)
    node_alive_throughout: bool = True
    answered_after: bool = False
    client_errors: list = dataclasses.field(default_factory=list)
    node_stderr: str = ''

    @property
    def bad(self) -> int:
        """Return how many bad requests were answered."""
        return sum(n for kind, n in self.by_kind.items() if kind != 'good')

    def summary(self) -> str:
        """One paragraph of figures."""
        p50, p99 = percentiles(self.latencies_ms)
        rss = [kib for _, kib in self.rss_kib]
        kinds = ', '.join(f'{k} {n}' for k, n in sorted(self.by_kind.items()))
        rate = self.answered / self.seconds if self.seconds else math.nan
        return (
            f'ik_node, {self.requests} solve_ik requests from {self.clients} client processes '
            f'(response history {self.client_depth}), {self.bad} bad:\n'
            f'  answered {self.answered}, timeouts {self.timeouts}, wrong answers '
            f'{self.wrong_count}, node alive throughout {self.node_alive_throughout}, answers '
            f'afterwards {self.answered_after}\n'
            f'  by kind: {kinds}\n'
            f'  round trip p50 {p50:.3f} ms, p99 {p99:.3f} ms, {rate:.0f} answers/s in all; '
            f'VmRSS {min(rss, default=0)}..{max(rss, default=0)} KiB')

    def problems(self) -> list[str]:
        """List what failed."""
        found = list(self.client_errors)
        if self.answered != self.requests or self.timeouts:
            found.append(f'{self.answered} of {self.requests} answered, {self.timeouts} '
                         f'timeouts: {self.lost[:5]}')
        if self.wrong_count:
            found.append(f'{self.wrong_count} wrong answers, e.g. {self.wrong[:5]}')
        if not self.node_alive_throughout or not self.answered_after:
            found.append(f'ik_node did not survive: {self.node_stderr[-2000:]}')
        return found


def ik_load(requests: int, clients: int = 4, depth: int = CLIENT_DEPTH) -> IKLoad:
    """Run ``clients`` client processes (response history ``depth``) against one ik_node."""
    from arm_kinematics_interfaces.srv import SolveIK
    from geometry_msgs.msg import Point

    figures = IKLoad(requests, clients, depth)
    node = Child.node('ik_node')
    harness = RosSession('test_probe')
    children: list[Child] = []
    try:
        client = harness.node.create_client(SolveIK, 'solve_ik')
        harness.call(client, SolveIK.Request(target=Point(x=0.25, y=0.05, z=0.05)))
        shares = [requests // clients + (k < requests % clients) for k in range(clients)]
        children = [script('ik-client', '--requests', str(n), '--index', str(k),
                           '--depth', str(depth),
                           stdin=True) for k, n in enumerate(shares)]

        def ready() -> bool:
            return all('ready' in c.stdout() or not c.alive() for c in children)

        wait_until(ready, DEADLINE_S * 3, period=0.05)
        for child in children:
            if child.alive():
                child.process.stdin.write('go\n')
                child.process.stdin.flush()
        start = time.monotonic()

        def done() -> bool:
            kib = vm_rss_kib(node.pid)
            if kib is not None:
                figures.rss_kib.append((round(time.monotonic() - start, 3), kib))
            if not node.alive():
                figures.node_alive_throughout = False
                return True
            return not any(c.alive() for c in children)

        wait_until(done, DEADLINE_S + IK_RUN_ALLOWANCE_S * requests, period=RSS_PERIOD_S)
        figures.seconds = time.monotonic() - start
        for child in children:
            if not child.wait(DEADLINE_S):
                figures.client_errors.append(f'client {child.argv[-1]} did not finish')
                continue
            lines = child.stdout().strip().splitlines()
            try:
                report = json.loads(lines[-1])
            except (IndexError, ValueError):
                figures.client_errors.append(f'client: no report: {child.stderr()[-2000:]}')
                continue
            if 'error' in report:
                figures.client_errors.append(report['error'])
                continue
            figures.answered += report['answered']
            figures.timeouts += report['timeouts']
            figures.lost += report['lost']
            figures.wrong += report['wrong']
            figures.wrong_count += report['wrong_count']
            figures.latencies_ms += report['latencies_ms']
            for kind, n in report['by_kind'].items():
                figures.by_kind[kind] = figures.by_kind.get(kind, 0) + n
        figures.node_alive_throughout &= node.alive()
        if node.alive():
            response = harness.call(client, SolveIK.Request(target=Point(x=0.25, y=0.05, z=0.05)))
            figures.answered_after = response.success
    finally:
        for child in children:
            child.kill()
        harness.close()
        node.stop()
        figures.node_stderr = node.stderr()
    return figures


# --- stopping under load -----------------------------------------------------------------------

# A node must be gone this long after SIGINT or SIGTERM, with exit 0 and no traceback [s].
STOP_DEADLINE_S = 1.0
# The load runs this long before the signal, from when the node is seen up [s].
LOAD_BEFORE_STOP_S = 0.5
# How long a node may take to come up on a loaded machine [s] (sysid_node took 8 s at a load
# average of 14 on 2 cores, and DEADLINE_S failed its stop trials as "did not come up").
START_TIMEOUT_S = 30.0
# How long a load child may take to leave after SIGINT before SIGKILL [s]: a load node killed
# stays in the ROS graph until its lease runs out, and the next trial waits for that.
LOAD_STOP_S = 3.0
# IK requests of the stop trials' client: seconds of calls, 0.2 s of CPU to draw (20 000 took
# 4 s, beside the starting ik_node, before the first call).
STOP_IK_REQUESTS = 2000
# Each node under its load: its ROS arguments and the children that load it.
STOP_NODES = tuple(spec.executable for spec in NODES)


@dataclasses.dataclass
class NodeLoad:
    """A node's ROS arguments and the children that load it."""

    ros_args: list
    children: list

    def go(self) -> None:
        """Tell the children that wait for it (the IK client) to start."""
        for child in self.children:
            if child.process.stdin is not None:
                child.process.stdin.write('go\n')
                child.process.stdin.flush()

    def close(self) -> None:
        """SIGINT every child, wait up to LOAD_STOP_S for each, then SIGKILL what is left."""
        for child in self.children:
            if child.alive():
                child.process.send_signal(signal.SIGINT)
        for child in self.children:
            child.wait(LOAD_STOP_S)
            child.close()


def node_load(executable: str) -> NodeLoad:
    """
    Return the load a node must stop under, its children started.

    fk_node: joint states at 1 kHz; ik_node: back-to-back /solve_ik calls; mock_hardware:
    1 kHz physics publishing at 1 kHz; sysid_node: fitting the mock's stream every 50 ms;
    motion_node: the mock's 1 kHz stream.
    """
    if executable == 'fk_node':
        return NodeLoad([], [script('publish', '--rate', '1000', '--seconds', '3600',
                                    '--reliability', 'best_effort', '--depth', '100',
                                    '--no-barrier')])
    if executable == 'ik_node':
        return NodeLoad([], [script('ik-client', '--requests', str(STOP_IK_REQUESTS), '--index',
                                    '0', '--depth', str(CLIENT_DEPTH), stdin=True)])
    if executable == 'mock_hardware':
        return NodeLoad(['-p', 'publish_rate:=1000.0'], [])
    mock = [Child.node('mock_hardware', '-p', 'publish_rate:=1000.0')]
    if executable == 'sysid_node':
        return NodeLoad(['-p', 'publish_period:=0.05', '-p', 'min_samples:=100'], mock)
    return NodeLoad([], mock)


def node_endpoints(ros: RosSession, names) -> set:
    """Return (node name, gid) of every /rosout publisher of the nodes ``names`` in the graph."""
    return {(info.node_name, bytes(info.endpoint_gid))
            for info in ros.node.get_publishers_info_by_topic('/rosout')
            if info.node_name in names}


def new_nodes_up(ros: RosSession, names, before: set) -> bool:
    """
    Return whether each of ``names`` has a /rosout publisher that is not in ``before``.

    So a node is seen started by its endpoint's gid, new, whatever the graph still lists of
    the last trial's node of that name (its leaving may be seen only when its lease ends).
    """
    new = {name for name, _ in node_endpoints(ros, names) - before}
    return set(names) <= new


def start_under_load(ros: RosSession, executable: str, prefix: Sequence[str] = ()
                     ) -> tuple[Child, NodeLoad, Optional[str]]:
    """
    Start a node and its load at once; return (node, load, None) once it ran LOAD_BEFORE_STOP_S.

    Or (node, load, problem). ``prefix`` e.g. ``('setsid',)``. The caller closes both.
    """
    before = node_endpoints(ros, {executable})
    load = node_load(executable)
    node = Child.node(executable, *load.ros_args, prefix=prefix)
    if not ros.spin_until(lambda: new_nodes_up(ros, {executable}, before) or not (
            node.alive()), START_TIMEOUT_S) or not node.alive():
        return node, load, f'{executable} did not come up: {node.stderr()[-500:]}'
    load.go()                                      # the IK client waits for its go
    ros.spin_for(LOAD_BEFORE_STOP_S)
    if not node.alive():
        return node, load, f'{executable} died under load: {node.stderr()[-500:]}'
    return node, load, None


def stop_trial(ros: RosSession, executable: str, signum: int,
               deadline: float = STOP_DEADLINE_S) -> Optional[str]:
    """
    Start a node under its load, send ``signum``; None if it stopped within ``deadline``.

    ``ros`` sees the node come up. One session serves every trial: Fast DDS 2.14 in these
    wheels can busy-wait forever destroying a participant while a discovery callback runs
    (eProsima/Fast-DDS#6513), and a session per trial destroyed one a trial.
    """
    node, load, problem = start_under_load(ros, executable)
    try:
        if problem is not None:
            return problem
        node.process.send_signal(signum)
        stopped = node.wait(deadline)
        code = node.stop(signal.SIGKILL) if not stopped else node.returncode
        err = node.stderr()
        if not stopped:
            return f'{executable} still running {deadline:g} s after {signum.name}'
        if code != 0 or 'Traceback' in err:
            return f'{executable} exited {code} after {signum.name}: {err[-800:]}'
        return None
    finally:
        node.close()
        load.close()


def stop_trials(tries: int, executables: Sequence[str] = STOP_NODES) -> list[str]:
    """Run ``tries`` stop trials per node and signal; returns the problems found."""
    problems = []
    with RosSession('stop_trials') as ros:
        for executable in executables:
            for signum in (signal.SIGINT, signal.SIGTERM):
                problems += _stop_block(ros, executable, signum, tries)
    return problems


def _stop_block(ros: RosSession, executable: str, signum: int, tries: int) -> list[str]:
    failed = [p for p in (stop_trial(ros, executable, signum) for _ in range(tries)) if p]
    print(f'[stop] {executable} {signum.name}: {tries - len(failed)} of {tries} clean '
          f'(exit 0 within {STOP_DEADLINE_S:g} s, no traceback)', flush=True)
    return failed


def wait_until(predicate: Callable[[], bool], timeout: float, period: float) -> bool:
    """Poll ``predicate`` every ``period`` s until it holds or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(period)
    return True


# --- the soak ---------------------------------------------------------------------------------

def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the soak, or one of the children."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--fk-seconds', type=float, default=60.0)
    parser.add_argument('--fk-rate', type=float, default=1000.0)
    parser.add_argument('--ik-requests', type=int, default=100_000)
    parser.add_argument('--clients', type=int, default=4)
    parser.add_argument('--stop-tries', type=int, default=100,
                        help='stop trials per node and signal (SIGINT, SIGTERM) under load, '
                        "and of each of terminal_stop.py's group-SIGINT trials")
    commands = parser.add_subparsers(dest='command')
    publish = commands.add_parser('publish')
    publish.add_argument('--rate', type=float, required=True)
    publish.add_argument('--seconds', type=float, required=True)
    publish.add_argument('--reliability', choices=('reliable', 'best_effort'), required=True)
    publish.add_argument('--depth', type=int, required=True)
    publish.add_argument('--fixed', action='store_true', help='send FIXED_Q every time')
    publish.add_argument('--no-barrier', action='store_true', help='start without "go"')
    publish.add_argument('--wait', type=float, default=START_TIMEOUT_S,
                         help='how long to wait for a subscriber [s]')
    client = commands.add_parser('ik-client')
    client.add_argument('--requests', type=int, required=True)
    client.add_argument('--index', type=int, required=True)
    client.add_argument('--depth', type=int, required=True)
    args = parser.parse_args(argv)
    if args.command == 'publish':
        return publish_main(args)
    if args.command == 'ik-client':
        return ik_client_main(args)
    # A domain of the soak's own (as the tests'), so a running demo is not disturbed.
    os.environ['ROS_DOMAIN_ID'] = (os.environ.get('ARM_KINEMATICS_SOAK_DOMAIN_ID')
                                   or str(10 + os.getpid() % 90))
    print(f'soak: ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, fk_node {args.fk_seconds:g} s '
          f'at {args.fk_rate:g} Hz, ik_node {args.ik_requests} requests from {args.clients} '
          'clients', flush=True)
    problems = stop_trials(args.stop_tries)
    import terminal_stop     # a terminal's Ctrl-C: up and each node, group SIGINTs (it imports us)
    problems += terminal_stop.terminal_trials(args.stop_tries)
    fk = fk_load(args.fk_seconds, args.fk_rate, warmup_s=min(10.0, args.fk_seconds / 3))
    print(fk.summary(), flush=True)
    problems += fk.problems()
    default = fk_load(args.fk_seconds, args.fk_rate, warmup_s=min(10.0, args.fk_seconds / 3),
                      node_args=(), depth=100)
    print("with fk_node's default QoS (loss reported, not checked):", flush=True)
    print(default.summary(), flush=True)
    problems += default.problems()
    ik = ik_load(args.ik_requests, args.clients)
    print(ik.summary(), flush=True)
    problems += ik.problems()
    lossy = ik_load(args.ik_requests // 5, args.clients, depth=SERVICES_DEFAULT_DEPTH)
    print('with the services default QoS in the clients, as RosSession creates them '
          '(reported, not checked):', flush=True)
    print(lossy.summary(), flush=True)
    for problem in problems:
        print(f'soak: FAILED: {problem}', file=sys.stderr)
    print('soak: ' + ('failed' if problems else 'every check held'), flush=True)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
