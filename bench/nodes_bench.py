"""
Node benchmark: ik_node's ``/solve_ik`` and fk_node's ``joint_states -> ee_pose`` over Fast DDS.

Figures, not asserts. Every node under test runs in its own process, started from its installed
entry point (``<prefix of arm_kinematics>/lib/arm_kinematics/{ik_node,fk_node}``); the client and
the load generator run in this process. Each exchange is measured beside a bare rclpy process
doing the same exchange with no work, in the same run: the ratio compares the node with what a
plain rclpy program does (the node may spin on a cheaper executor, so it can be below 1).
The bare processes are this file run with ``--role trigger|relay``: bare rclpy as its examples
write it, ``rclpy.spin(node)`` on the default executor (rclpy's SingleThreadedExecutor). The
goals compare the nodes with these. Two more servers, ``--role trigger-events|canned``, are spun
by ``ros.common.run_node`` on the executor ik_node uses (rclpy's EventsExecutor): an empty
Trigger there shows what the executor alone gains, and the canned SolveIK (below) what the
interface costs on it.

* Service round trip: one client makes sequential calls, each one ``call_async`` then
  ``executor.spin_once(timeout_sec=SPIN_STEP_S)`` until the future is done (never
  ``spin_until_future_complete`` over and over: it slows down call after call with this
  rclpy); the time from just before ``call_async`` to the future being done is one round trip.
  ``/solve_ik`` gets IK_TARGETS reachable tool-down targets in turn (each checked solvable here
  first) with no seed; the bare server is an empty ``std_srvs/Trigger`` in its own process.
  ``--role canned`` answers the same SolveIK requests with one prebuilt typical
  answer (the solution, no alternatives: the common request; no math): it separates what the
  interface costs (its messages, converted to and from Python on both sides) from
  what ik_node's own work adds. After SERVICE_WARMUP calls each, the servers take turns in
  SERVICE_BLOCKS blocks of SERVICE_BLOCK calls each (a b c, c b a, ...), so drift on a shared
  machine hits all alike;
  calls/s is calls over the summed time of the blocks.
* JointState -> PoseStamped hop: this process publishes ``joint_states`` at each rate of
  RATES_HZ and subscribes ``ee_pose``; the latency runs from just before ``publish`` to the start
  of our callback for the pose of the same message, matched by header.stamp (fk_node copies
  it; every message has its own: sec = segment tag, nanosec = sequence number). The bare relay
  copies the stamp into an empty PoseStamped (frame base_link, no math) with fk_node's QoS
  (ros_common's JOINT_STATE_QOS in, POSE_QOS out, both ``overridable`` as in fk_node; the
  reliability and durability of both nodes' endpoints are compared from the ROS graph before
  measuring, a difference is noted). Our publisher is reliable, keep last 100, as
  ros2_control's joint_state_broadcaster is reliable (SystemDefaultsQoS); against the nodes'
  best-effort subscriptions the hop is best effort. Our pose subscriptions are reliable, keep
  last SINK_DEPTH, so a slow sink is not what loses poses. The send loop publishes when due and
  otherwise waits for poses and takes them (blocking until SPIN_EARLY_S before the next send
  when there is time, else polling), with a Poller on one rcl wait set rather than rclpy's
  executor, whose ``spin_once`` costs ~4x the CPU: at 3 kHz the executor alone kept this process
  ~90% busy on a 2-CPU machine, starving the node under test (NODES_BENCH_SINK=executor: the
  executor anyway). Per rate, after TOPIC_WARMUP_S of warm-up each, TOPIC_SEGMENTS segments of
  TOPIC_SEGMENT_S alternate bare, node, node, bare, ...; after each we wait up to DRAIN_S for
  stragglers. Loss: sent - received (unique stamps).

Before measuring, every process must be discovered (``service_is_ready``, matched publishers and
subscriptions, then one pose through the whole path), each within DISCOVERY_S, and no other run
may share our domain. CPU columns cover the measured stretches: ``node CPU`` is the node's (or
bare) process, all threads (/proc/<pid>/task/*/schedstat), per exchange and as a share of one
CPU; ``bench`` is this process; ``other`` is the rest of the machine (/proc/stat busy time minus
ours). Other engineers' tests share this machine: each unit (the service calls, each rate)
first waits up to QUIET_WAIT_S for the others to use under QUIET_SHARE of a CPU, and a stretch
(a block of calls, a segment) during which they used over BUSY_SHARE is measured again (REDOS
times at most, MAX_REDOS in all, none after BUDGET_S); the quietest try is kept, a note names
the busiest other processes, and a node row so measured is marked "(machine busy)": its figures,
loss above all, then say more about the machine than about the node. The rates are measured
from arm_kinematics.core.names import BASE_FRAME
from the fastest down (the most sensitive first) and printed in order.
Children get SIGINT at the end (SIGKILL after STOP_S), and SIGTERM if this process dies
(``setpriv --pdeathsig``). All processes use ROS_DOMAIN_ID DOMAIN_ID (from our pid, never 42,
the tests' default) and discovery on localhost only.
Run alone: ``. tools/env.sh && python bench/nodes_bench.py``.
"""

from __future__ import annotations

import argparse
import gc
import importlib.metadata
import math
import os
import pathlib
import platform
import signal
import struct
import sys
import time
from typing import Callable, NamedTuple, Optional

from arm_kinematics.core import kinematics
from arm_kinematics.core.config import default_config
from arm_kinematics.core.names import BASE_FRAME
from arm_kinematics.nodes.ik_node import IKNode
from arm_kinematics.ros.child import Child, node_executable
from arm_kinematics.ros.common import (
    EXECUTOR_VARIABLE, JOINT_STATE_QOS, overridable, POSE_QOS, run_node)
import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
SEED = 20240611
DOMAIN_ID = 100 + os.getpid() % 100      # ROS_DOMAIN_ID of our processes: 100..199, never 42
DISCOVERY_S = 20.0           # deadline for a child to start and be matched [s]
STOP_S = 5.0                 # SIGINT, then this long before SIGKILL [s]
SPIN_STEP_S = 0.1            # spin_once timeout while a service call is pending [s]
SERVICE_WARMUP = 300         # calls to each server before measuring
SERVICE_BLOCK = 500          # calls per measured block
SERVICE_BLOCKS = 4           # measured blocks per server (bare, node, node, bare, ...)
IK_TARGETS = 200             # distinct reachable targets, called in turn
RATES_HZ = (100, 1000, 3000)
TOPIC_SEGMENT_S = 0.75       # seconds of one measured segment
TOPIC_SEGMENTS = 4           # segments per implementation and rate (3 s in all)
TOPIC_WARMUP_S = 0.5         # unmeasured publishing per implementation and rate [s]
DRAIN_S = 1.0                # longest wait for stragglers after a segment [s]
QUIET_S = 0.2                # ... ending early once all arrived or nothing came for this long
SINK_DEPTH = 1000            # our ee_pose subscriptions: reliable, keep last SINK_DEPTH
DRIVER_DEPTH = 100           # our joint_states publisher: reliable, keep last DRIVER_DEPTH
POOL = 1000                  # distinct joint states, published in turn
LIGHT_SINK = os.environ.get('NODES_BENCH_SINK', 'poller') != 'executor'   # see Poller
SPIN_EARLY_S = 2e-4          # a blocking wait returns ~0.1-0.3 ms late: stop this early
MAX_LAG_S = 0.005            # a send this late restarts the schedule (no catch-up burst) [s]
BUSY_SHARE = 0.25            # others using more of a CPU than this while we measure: again
QUIET_SHARE = 0.10           # before measuring, wait for others to use less than this ...
QUIET_PROBE_S = 0.3          # ... over this long [s] ...
QUIET_WAIT_S = 2.0           # ... at most this long [s]
REDOS = 3                    # a stretch (block, segment) measured again at most this often ...
MAX_REDOS = 24               # ... and this many in the whole module (the quietest try is kept) ...
BUDGET_S = 40.0              # ... and none after this long in the module [s]
GOAL_RATIO = 1.2             # node p50 / bare p50 at most
LOSSLESS_FROM_HZ = 1000      # goal: nothing lost at this rate and above

TRIGGER_SERVICE = 'bare/trigger'
EVENTS_TRIGGER_SERVICE = 'bare/trigger_events'
CANNED_SERVICE = 'bare/solve_ik'
RELAY_INPUT = 'bare/joint_states'
RELAY_OUTPUT = 'bare/ee_pose'
WARMUP_TAG = 1               # header.stamp.sec of unmeasured messages; segments count from 2
SERVICE_EXCHANGE = '/solve_ik round trip'
BARE, NODE, EXTRA, EVENTS = 'bare', 'node', 'extra', 'events'


# ---------------------------------------------------------------------------------------------
# The bare processes (--role trigger | relay)
# ---------------------------------------------------------------------------------------------

def bare_trigger_node(name: str = 'bare_trigger', service: str = TRIGGER_SERVICE,
                      **node_options):
    """Make an empty std_srvs/Trigger server on ``service``."""
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    def on_trigger(request, response):
        response.success = True
        return response

    node = Node(name, **node_options)
    node.create_service(Trigger, service, on_trigger)
    return node


def events_trigger_node(**node_options):
    """Make the empty Trigger server that run_node spins on ik_node's executor."""
    return bare_trigger_node('bare_trigger_events', EVENTS_TRIGGER_SERVICE, **node_options)


def bare_relay_node(**node_options):
    """Make a relay: JointState on RELAY_INPUT -> PoseStamped (same stamp) on RELAY_OUTPUT."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    node = Node('bare_relay', **node_options)
    publisher = node.create_publisher(PoseStamped, RELAY_OUTPUT, **overridable(POSE_QOS))

    def on_joint_state(message):
        pose = PoseStamped()
        pose.header.stamp = message.header.stamp
        pose.header.frame_id = BASE_FRAME
        publisher.publish(pose)

    node.create_subscription(JointState, RELAY_INPUT, on_joint_state,
                             **overridable(JOINT_STATE_QOS))
    return node


def canned_solve_ik_node(**node_options):
    """Make a SolveIK server on CANNED_SERVICE answering every call with one canned answer."""
    from arm_kinematics_interfaces.srv import SolveIK
    from rclpy.node import Node

    node = Node('bare_solve_ik', **node_options)
    arm = default_config()
    # A typical answer: the median number of branches over the targets the benchmark sends.
    results = [kinematics.ik((r.target.x, r.target.y, r.target.z), arm)
               for r in ik_requests(IK_TARGETS)]
    branches = sorted(len(result.solutions) for result in results)[len(results) // 2]
    result = next(result for result in results if len(result.solutions) == branches)
    answer = SolveIK.Response(success=True, error_code=int(result.status),
                              message=result.message)
    answer.joint_names = list(arm.joint_names)
    answer.positions = result.best.tolist()
    node.create_service(SolveIK, CANNED_SERVICE, lambda request, response: answer)
    return node


def bare_rclpy_main(make_node: Callable, args: list) -> int:
    """
    Spin a bare node the way rclpy's examples do: ``rclpy.spin`` on the default executor.

    rclpy's signal handlers: SIGINT ends the spin with KeyboardInterrupt (SIGTERM, with
    ExternalShutdownException), and the process exits 0.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = make_node()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# Bare rclpy processes (rclpy.spin), and those spun by run_node on ik_node's executor.
BARE_ROLES = {'trigger': bare_trigger_node, 'relay': bare_relay_node}
RUN_NODE_ROLES = {'trigger-events': events_trigger_node, 'canned': canned_solve_ik_node}


# ---------------------------------------------------------------------------------------------
# Child processes and CPU accounting
# ---------------------------------------------------------------------------------------------

def process_cpu(pid) -> float:
    """CPU time of every thread of a process so far [s] (0 once it is gone)."""
    total = 0
    try:
        tasks = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return 0.0
    for task in tasks:
        try:
            with open(f'/proc/{pid}/task/{task}/schedstat') as file:
                total += int(file.read().split()[0])
        except (OSError, ValueError, IndexError):
            pass   # a thread that ended meanwhile
    return total * 1e-9


def machine_cpu() -> tuple[float, float]:
    """Busy and stolen CPU time of the whole machine so far [s], from /proc/stat."""
    with open('/proc/stat') as file:
        fields = [int(v) for v in file.readline().split()[1:]]
    tick = os.sysconf('SC_CLK_TCK')
    user, nice, system, _, _, irq, softirq, steal = fields[:8]
    return (user + nice + system + irq + softirq) / tick, steal / tick


def child_env() -> dict:
    """Environment of the children: our domain, the repo's source first, default executors."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONUNBUFFERED='1')
    env.pop(EXECUTOR_VARIABLE, None)    # the rows' labels say which executor spins what
    env['PYTHONPATH'] = os.pathsep.join(filter(None, (str(REPO), env.get('PYTHONPATH'))))
    return env


class Children:
    """The children of one exchange; every one is stopped on leaving the block."""

    def __init__(self) -> None:
        self.children: list[Child] = []
        self.notes: list[str] = []

    def node(self, name: str) -> Child:
        """Start an installed arm_kinematics node."""
        self.children.append(Child([node_executable(name)], env=child_env(), label=name))
        return self.children[-1]

    def bare(self, role: str) -> Child:
        """Start one of our bare processes."""
        self.children.append(Child([sys.executable, __file__, '--role', role], env=child_env(),
                                   label=f'bare {role}'))
        return self.children[-1]

    def __enter__(self) -> 'Children':
        return self

    def __exit__(self, *_) -> None:
        for child in self.children:
            code = child.stop()
            if code != 0:
                tail = ''.join(child.stderr().splitlines(True)[-5:]).strip()
                self.notes.append(f'{child.label} exited with {code}: {tail}')
            child.close()
        self.children.clear()


class Usage:
    """CPU used while measuring one implementation, summed over its measured stretches."""

    def __init__(self, node: Child, children: Children) -> None:
        self.node, self.children = node, children
        self.wall = self.node_s = self.bench_s = self.other_s = self.steal_s = 0.0
        self.count = 0

    def snapshot(self) -> tuple:
        """Wall clock, the node's, ours (this process), all our processes' and machine CPU."""
        ours = process_cpu(os.getpid())
        node = self.node.cpu_seconds()
        everyone = ours + sum(child.cpu_seconds() for child in self.children.children)
        return (time.perf_counter(), node, ours, everyone) + machine_cpu()

    def add(self, before: tuple, after: tuple, exchanges: int) -> None:
        """Add one stretch of ``exchanges`` between two snapshots."""
        wall, node, ours, everyone, busy, steal = (b - a for a, b in zip(before, after))
        self.wall += wall
        self.node_s += node
        self.bench_s += ours
        self.other_s += max(0.0, busy - everyone)
        self.steal_s += steal
        self.count += exchanges

    def merge(self, other: 'Usage') -> None:
        """Add another Usage's stretches."""
        self.wall += other.wall
        self.node_s += other.node_s
        self.bench_s += other.bench_s
        self.other_s += other.other_s
        self.steal_s += other.steal_s
        self.count += other.count


def others_share(usages) -> float:
    """Share of one CPU the rest of the machine used over the stretches of ``usages``."""
    wall = sum(usage.wall for usage in usages)
    return sum(usage.other_s for usage in usages) / wall if wall > 0 else math.nan


def wait_for_quiet(children: Children) -> float:
    """Wait (up to QUIET_WAIT_S) until the rest of the machine is quiet; its last share."""
    deadline = time.perf_counter() + QUIET_WAIT_S
    while True:
        probe = Usage(children.children[0], children)
        before = probe.snapshot()
        time.sleep(QUIET_PROBE_S)
        probe.add(before, probe.snapshot(), 1)
        share = others_share([probe])
        if share < QUIET_SHARE or time.perf_counter() > deadline:
            return share


class Redo:
    """
    Measure stretches again while the rest of the machine was busy during them.

    A stretch (returns (data, Usage)) whose others' CPU share exceeds BUSY_SHARE is measured
    again, up to REDOS times, MAX_REDOS in all and not after BUDGET_S in the module; the
    quietest try is kept. One Redo per unit (the service calls, each rate) notes what it did.
    """

    budget_used = 0

    def __init__(self, what: str, children: Children, start: float) -> None:
        self.what, self.children, self.start = what, children, start
        self.redone = self.kept_busy = self.stretches = 0
        self.busiest = 0.0
        self.waited = wait_for_quiet(children)
        self.began = time.perf_counter()
        self.processes = foreign_cpu(children)

    def __call__(self, stretch: Callable[[], tuple]) -> tuple:
        """Run one stretch (again while others were busy); return the quietest try."""
        best, best_share = None, math.inf
        for attempt in range(REDOS + 1):
            data, usage = stretch()
            share = others_share([usage])
            self.busiest = max(self.busiest, share)
            if share < best_share:
                best, best_share = (data, usage), share
            if (share <= BUSY_SHARE or attempt == REDOS or Redo.budget_used >= MAX_REDOS
                    or time.perf_counter() > self.start + BUDGET_S):
                break
            Redo.budget_used += 1
            self.redone += 1
        self.stretches += 1
        self.kept_busy += best_share > BUSY_SHARE
        return best

    def note(self) -> Optional[str]:
        """Say what was done again and who else was busy; None if the machine stayed quiet."""
        if not self.redone and not self.kept_busy:
            return None
        took = time.perf_counter() - self.began
        busiest = sorted(((seconds - self.processes.get(key, 0.0), command_line(*key))
                          for key, seconds in foreign_cpu(self.children).items()), reverse=True)
        names = ', '.join(f'{name} {100 * seconds / took:.0f}%'
                          for seconds, name in busiest[:3] if seconds > 0.01 * took)
        return (f'{self.what}: the rest of the machine used up to {100 * self.busiest:.0f}% of '
                f'a CPU (before: {100 * self.waited:.0f}%; busiest still running: '
                f'{names or "none"}); {self.redone} stretches measured again, '
                f'{self.kept_busy} of {self.stretches} kept with others over '
                f'{100 * BUSY_SHARE:.0f}%')


def command_line(pid: int, name: str, width: int = 40) -> str:
    """Return a process' command line, shortened (its name if it is gone)."""
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as file:
            words = file.read().split(b'\0')
    except OSError:
        return name
    line = ' '.join(os.path.basename(w.decode(errors='replace')) if i == 0 else
                    w.decode(errors='replace') for i, w in enumerate(words) if w)
    return (line or name) if len(line) <= width else line[:width - 3] + '...'


def foreign_cpu(children: Children) -> dict:
    """CPU time so far [s] of every process but ours, by (pid, command), from /proc (ticks)."""
    ours = {os.getpid()} | {child.process.pid for child in children.children}
    tick = os.sysconf('SC_CLK_TCK')
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) in ours:
            continue
        try:
            with open(f'/proc/{entry}/stat') as file:
                stat = file.read()
        except OSError:
            continue
        name = stat[stat.index('(') + 1:stat.rindex(')')]
        fields = stat[stat.rindex(')') + 2:].split()
        found[(int(entry), name)] = (int(fields[11]) + int(fields[12])) / tick
    return found


# ---------------------------------------------------------------------------------------------
# Our side: a private context per exchange
# ---------------------------------------------------------------------------------------------

def ros_session(name: str):
    """Open a private session in our domain, SIGINT left to Python (the children get it)."""
    from arm_kinematics.ros.session import RosSession

    return RosSession(name, domain_id=DOMAIN_ID, signal_handlers=False)


def spin_until(ros, predicate: Callable[[], bool], children: tuple, what: str) -> None:
    """Spin until ``predicate()``; RuntimeError after DISCOVERY_S or if a child exits."""
    deadline = time.monotonic() + DISCOVERY_S
    while not predicate():
        for child in children:
            child.check_alive()
        if time.monotonic() > deadline:
            raise RuntimeError(f'{what}: not within {DISCOVERY_S:g} s')
        ros.executor.spin_once(timeout_sec=0.05)


def check_alone(ros, names: tuple) -> None:
    """Raise RuntimeError if another run shares our domain (a node name seen twice)."""
    seen = ros.node.get_node_names()
    twice = [name for name in names if seen.count(name) > 1]
    if twice:
        raise RuntimeError(f'ROS_DOMAIN_ID {DOMAIN_ID} is in use by another run '
                           f'({", ".join(twice)} seen twice): run again')


class Row(NamedTuple):
    """One table row: latency percentiles [s], rate [1/s], loss and CPU use."""

    exchange: str
    implementation: str
    p50: float
    p99: float
    rate: float
    sent: Optional[int]          # None: a service (no loss)
    lost: Optional[int]
    usage: Usage
    kind: str                    # BARE (the reference), NODE (under test, with goals) or EXTRA
    hz: Optional[int] = None     # topic rows: the nominal input rate
    late_p99: float = math.nan   # topic rows: p99 of how late our sends were [s]


def percentile(values: list, q: float) -> float:
    """Return the q-th percentile of values (nan if there are none)."""
    return float(np.percentile(np.asarray(values), q)) if values else math.nan


# ---------------------------------------------------------------------------------------------
# /solve_ik beside a bare Trigger
# ---------------------------------------------------------------------------------------------

def ik_requests(count: int) -> list:
    """Make SolveIK requests for reachable tool-down targets (each solvable here, free)."""
    from arm_kinematics.motion.collision import CollisionModel, ik_collision_free
    from arm_kinematics_interfaces.srv import SolveIK

    arm = default_config()
    model = CollisionModel(arm)       # ik_node's default bodies: it refuses colliding targets
    rng = np.random.default_rng(SEED)
    requests = []
    while len(requests) < count:
        q = rng.uniform(arm.lower, arm.upper)
        q[3] = kinematics.TOOL_DOWN_PITCH - q[1] - q[2]
        q[4] = 0.0
        if not arm.lower[3] <= q[3] <= arm.upper[3]:
            continue
        target = kinematics.fk_position(q, arm)
        if not ik_collision_free(target, model).ok:
            continue
        request = SolveIK.Request()
        request.target.x, request.target.y, request.target.z = (float(v) for v in target)
        requests.append(request)
    return requests


def call_block(ros, client, requests: list, count: int, start: int) -> tuple:
    """``count`` sequential calls: (round trips [s], elapsed [s], answers without success)."""
    times, failed = [], 0
    executor, clock = ros.executor, time.perf_counter
    began = clock()
    for index in range(start, start + count):
        sent = clock()
        future = client.call_async(requests[index % len(requests)])
        while not future.done():
            executor.spin_once(timeout_sec=SPIN_STEP_S)
        times.append(clock() - sent)
        failed += not future.result().success
    return times, clock() - began, failed


def alternating(keys: tuple, blocks: int) -> list:
    """Each key ``blocks`` times, in rounds forward and back: a b c, c b a, a b c, ..."""
    return [key for round_ in range(blocks) for key in (keys if round_ % 2 == 0 else keys[::-1])]


def service_blocks(ros, servers: dict, children: Children, redo: Redo) -> dict:
    """Call in alternating blocks: {kind: (round trips, elapsed, failed, usage)}."""
    results = {kind: ([], 0.0, 0, Usage(servers[kind][0], children)) for kind in servers}
    for index, kind in enumerate(alternating(tuple(servers), SERVICE_BLOCKS)):
        process, client, requests = servers[kind]

        def stretch() -> tuple:
            process.check_alive()
            usage = Usage(process, children)
            gc.collect()
            gc.disable()
            try:
                before = usage.snapshot()
                block = call_block(ros, client, requests, SERVICE_BLOCK, index * SERVICE_BLOCK)
                usage.add(before, usage.snapshot(), SERVICE_BLOCK)
            finally:
                gc.enable()
            return block, usage

        (block, seconds, bad), usage = redo(stretch)
        times, elapsed, failed, total = results[kind]
        total.merge(usage)
        results[kind] = (times + block, elapsed + seconds, failed + bad, total)
    return results


def service_rows(notes: list, start: float) -> list[Row]:
    """Measure the bare Trigger rows (rclpy.spin, EventsExecutor), canned SolveIK and ik_node."""
    from arm_kinematics_interfaces.srv import SolveIK
    from std_srvs.srv import Trigger

    ik_calls = ik_requests(IK_TARGETS)
    labels = {BARE: 'bare std_srvs/Trigger', EVENTS: 'Trigger, EventsExecutor',
              EXTRA: 'SolveIK canned, Events', NODE: 'ik_node SolveIK'}
    with Children() as children, ros_session('nodes_bench_client') as ros:
        servers = {
            BARE: (children.bare('trigger'), ros.node.create_client(Trigger, TRIGGER_SERVICE),
                   [Trigger.Request()]),
            EVENTS: (children.bare('trigger-events'),
                     ros.node.create_client(Trigger, EVENTS_TRIGGER_SERVICE),
                     [Trigger.Request()]),
            EXTRA: (children.bare('canned'), ros.node.create_client(SolveIK, CANNED_SERVICE),
                    ik_calls),
            NODE: (children.node('ik_node'), ros.node.create_client(SolveIK, 'solve_ik'),
                   ik_calls),
        }
        for process, client, _ in servers.values():
            spin_until(ros, client.service_is_ready, (process,), f'{client.srv_name} ready')
        check_alone(ros, ('ik_node', 'bare_trigger', 'bare_trigger_events', 'bare_solve_ik'))
        for process, client, requests in servers.values():
            _, _, failed = call_block(ros, client, requests, SERVICE_WARMUP, 0)
            if failed:
                raise RuntimeError(f'{client.srv_name}: {failed} of {SERVICE_WARMUP} '
                                   'warm-up answers without success')
        redo = Redo(SERVICE_EXCHANGE, children, start)
        results = service_blocks(ros, servers, children, redo)
        notes.append(redo.note())
    notes.extend(children.notes)
    rows = []
    for kind in (BARE, EVENTS, EXTRA, NODE):
        times, elapsed, failed, usage = results[kind]
        if failed:
            notes.append(f'{labels[kind]}: {failed} of {len(times)} answers without success')
        rows.append(Row(SERVICE_EXCHANGE, labels[kind], percentile(times, 50),
                        percentile(times, 99), len(times) / elapsed, None, None, usage, kind))
    return rows


# ---------------------------------------------------------------------------------------------
# joint_states -> ee_pose beside a bare relay
# ---------------------------------------------------------------------------------------------

class Sink:
    """Receive times of poses by sequence number, for the segment whose tag is current."""

    def __init__(self) -> None:
        self.tag = WARMUP_TAG
        self.received: dict[int, float] = {}
        self.duplicates = self.strays = 0
        self.last = 0.0

    def start(self, tag: int) -> None:
        """Count the poses stamped with ``tag`` from now on."""
        self.tag, self.received = tag, {}

    def on_pose(self, data: bytes) -> None:
        """Note when the pose of one of our messages came back (a raw CDR PoseStamped)."""
        now = time.perf_counter()
        # CDR: 4 bytes of encapsulation (byte 1: 1 little endian), header.stamp sec, nanosec
        sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
        self.last = now
        if sec != self.tag:
            self.strays += sec != WARMUP_TAG
        elif nanosec in self.received:
            self.duplicates += 1
        else:
            self.received[nanosec] = now


class Poller:
    """
    Wait for poses on one subscription and take them, without the executor.

    rclpy's executor rebuilds its wait set in Python on every ``spin_once`` (~70 us CPU here);
    this keeps one rcl wait set of the one subscription (~20 us), so at 3 kHz the load
    generator leaves the node under test the CPU it needs. rclpy's internal API, as its
    executor uses it; None where this rclpy does not have it (the executor is used then).
    """

    def __init__(self, ros, subscription, on_raw: Callable[[bytes], None]) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self.context, self.subscription, self.on_raw = ros.context, subscription, on_raw
        self.wait_set = rclpy_implementation.WaitSet(1, 0, 0, 0, 0, 0, ros.context.handle)

    @classmethod
    def make(cls, ros, subscription, on_raw) -> Optional['Poller']:
        """Return a Poller, or None if this rclpy lacks what it uses."""
        try:
            poller = cls(ros, subscription, on_raw)
            poller(0.0)
            return poller
        except (ImportError, AttributeError, TypeError):
            return None

    def __call__(self, timeout: float) -> None:
        """Wait up to ``timeout`` [s] for poses, then take every one there is."""
        handle = self.subscription.handle
        with self.context.handle, handle:
            self.wait_set.clear_entities()
            self.wait_set.add_subscription(handle)
            self.wait_set.wait(int(timeout * 1e9))
            while True:
                taken = handle.take_message(self.subscription.msg_type, True)
                if taken is None:
                    return
                self.on_raw(taken[0])


class Path(NamedTuple):
    """One implementation of the hop: its process, our publisher, subscription and sink."""

    label: str
    process: Child
    publisher: object
    subscription: object
    sink: Sink
    poll: Callable[[float], None]    # wait up to (s) for poses and take them


def joint_states(count: int) -> list:
    """``count`` JointState messages of the arm (position, velocity, effort), random joints."""
    from sensor_msgs.msg import JointState

    arm = default_config()
    rng = np.random.default_rng(SEED + 1)
    messages = []
    for q in rng.uniform(arm.lower, arm.upper, (count, len(arm.joint_names))):
        message = JointState()
        message.name = list(arm.joint_names)
        message.position = q.tolist()
        message.velocity = [0.0] * len(q)
        message.effort = [0.0] * len(q)
        messages.append(message)
    return messages


def publish_paced(path: Path, pool: list, rate: float, seconds: float,
                  tag: int) -> tuple[list, list]:
    """Publish at ``rate`` for ``seconds``, taking poses in between: (send times, lateness)."""
    count = max(1, round(rate * seconds))
    period = 1.0 / rate
    publish, poll, clock = path.publisher.publish, path.poll, time.perf_counter
    sends, late = [0.0] * count, [0.0] * count
    next_send = clock()
    sequence = 0
    while sequence < count:
        now = clock()
        if now >= next_send:
            message = pool[sequence % len(pool)]
            message.header.stamp.sec = tag
            message.header.stamp.nanosec = sequence
            sends[sequence] = clock()
            late[sequence] = sends[sequence] - next_send
            publish(message)
            sequence += 1
            next_send += period
            if now - next_send > MAX_LAG_S:
                next_send = now
        elif next_send - now > 2 * SPIN_EARLY_S:
            poll(next_send - now - SPIN_EARLY_S)
        else:
            poll(0.0)
    return sends, late


def drain(ros, sink: Sink, expected: int) -> None:
    """Spin until ``expected`` poses came, none came for QUIET_S, or DRAIN_S passed."""
    start = time.perf_counter()
    while len(sink.received) < expected:
        now = time.perf_counter()
        if now - start > DRAIN_S or now - max(sink.last, start) > QUIET_S:
            return
        ros.executor.spin_once(timeout_sec=0.01)


def first_pose(ros, path: Path, pool: list) -> None:
    """Publish until a pose comes back: the whole path is matched."""
    path.sink.start(WARMUP_TAG)
    deadline = time.monotonic() + DISCOVERY_S
    sequence = 0
    while not path.sink.received:
        path.process.check_alive()
        if time.monotonic() > deadline:
            raise RuntimeError(f'no pose through {path.label} within {DISCOVERY_S:g} s')
        message = pool[sequence % len(pool)]
        message.header.stamp.sec, message.header.stamp.nanosec = WARMUP_TAG, sequence
        path.publisher.publish(message)
        sequence += 1
        end = time.monotonic() + 0.05
        while not path.sink.received and time.monotonic() < end:
            ros.executor.spin_once(timeout_sec=0.01)


def qos_differences(ros) -> list[str]:
    """Compare the reliability and durability of fk_node's and the relay's endpoints."""
    def policies(topic: str, node_name: str, publishers: bool) -> list:
        infos = (ros.node.get_publishers_info_by_topic(topic) if publishers
                 else ros.node.get_subscriptions_info_by_topic(topic))
        return sorted((info.qos_profile.reliability.name, info.qos_profile.durability.name)
                      for info in infos if info.node_name == node_name)

    endpoints = (('joint_states subscription', 'joint_states', RELAY_INPUT, False),
                 ('ee_pose publisher', 'ee_pose', RELAY_OUTPUT, True))
    deadline = time.monotonic() + 3.0
    while True:   # the graph may name an endpoint's node a little after discovering it
        found = [(what, policies(f'/{node_topic}', 'fk_node', publishers),
                  policies(f'/{bare_topic}', 'bare_relay', publishers))
                 for what, node_topic, bare_topic, publishers in endpoints]
        if all(node and bare for _, node, bare in found) or time.monotonic() > deadline:
            break
        ros.executor.spin_once(timeout_sec=0.1)
    return [f'{what}: fk_node {node}, bare relay {bare}'
            for what, node, bare in found if node != bare or not node]


class Segment(NamedTuple):
    """One measured segment of one implementation."""

    latencies: list
    late: list
    sent: int
    lost: int
    span: float                  # seconds of sending, one period added


class Measured:
    """What the kept segments of one implementation at one rate gave."""

    def __init__(self, usage: Usage) -> None:
        self.latencies: list = []
        self.late: list = []
        self.sent = self.lost = 0
        self.span = 0.0
        self.usage = usage
        self.losses: list[tuple[int, float]] = []    # (lost, others' CPU share) per segment

    def add(self, segment: Segment, usage: Usage) -> None:
        """Add one kept segment."""
        self.latencies += segment.latencies
        self.late += segment.late
        self.sent += segment.sent
        self.lost += segment.lost
        self.span += segment.span
        self.usage.merge(usage)
        self.losses.append((segment.lost, others_share([usage])))


def run_segment(ros, path: Path, pool: list, rate: float, tag: int,
                children: Children) -> tuple[Segment, Usage]:
    """One measured segment: publish, drain, match the poses by stamp."""
    path.process.check_alive()
    path.sink.start(tag)
    usage = Usage(path.process, children)
    gc.collect()
    gc.disable()
    try:
        before = usage.snapshot()
        sends, late = publish_paced(path, pool, rate, TOPIC_SEGMENT_S, tag)
        drain(ros, path.sink, len(sends))
        after = usage.snapshot()
    finally:
        gc.enable()
    usage.add(before, after, len(sends))
    received = path.sink.received
    latencies = [received[i] - sends[i] for i in sorted(received) if i < len(sends)]
    return Segment(latencies, late, len(sends), len(sends) - len(latencies),
                   (sends[-1] - sends[0]) * len(sends) / max(1, len(sends) - 1)), usage


def topic_rows(notes: list, start: float) -> list[Row]:
    """Measure the bare relay and fk_node rows at each rate of RATES_HZ."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    driver_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DRIVER_DEPTH,
                            reliability=ReliabilityPolicy.RELIABLE)
    sink_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SINK_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE)
    pool = joint_states(POOL)
    rows = []
    with Children() as children, ros_session('nodes_bench_driver') as ros:
        paths = {}
        for kind, label, process, (input_topic, output_topic) in (
                (BARE, 'bare relay', children.bare('relay'), (RELAY_INPUT, RELAY_OUTPUT)),
                (NODE, 'fk_node', children.node('fk_node'), ('joint_states', 'ee_pose'))):
            sink = Sink()
            subscription = ros.node.create_subscription(PoseStamped, output_topic, sink.on_pose,
                                                        sink_qos, raw=True)
            poller = Poller.make(ros, subscription, sink.on_pose) if LIGHT_SINK else None
            paths[kind] = Path(
                label, process, ros.node.create_publisher(JointState, input_topic, driver_qos),
                subscription, sink,
                poller or (lambda timeout: ros.executor.spin_once(timeout_sec=timeout)))
        for path in paths.values():
            spin_until(ros, lambda: (path.publisher.get_subscription_count() >= 1
                                     and path.subscription.get_publisher_count() >= 1),
                       (path.process,), f'{path.label} matched')
            first_pose(ros, path, pool)
        check_alone(ros, ('fk_node', 'bare_relay'))
        notes += [f'QoS differs (or is not known), the comparison may not be fair: {difference}'
                  for difference in qos_differences(ros)]
        tags = iter(range(WARMUP_TAG + 1, 1 << 31))

        by_rate = {}
        for rate in sorted(RATES_HZ, reverse=True):     # the most sensitive first
            redo = Redo(f'{rate} Hz', children, start)
            for path in paths.values():
                path.sink.start(WARMUP_TAG)
                publish_paced(path, pool, rate, TOPIC_WARMUP_S, WARMUP_TAG)
                drain(ros, path.sink, 1 << 30)
            measured = {kind: Measured(Usage(path.process, children))
                        for kind, path in paths.items()}
            for kind in alternating((BARE, NODE), TOPIC_SEGMENTS):
                measured[kind].add(*redo(lambda: run_segment(ros, paths[kind], pool, rate,
                                                             next(tags), children)))
            by_rate[rate] = measured, redo.note()
        for rate in RATES_HZ:
            measured, note = by_rate[rate]
            notes.append(note)
            for kind, path in paths.items():
                got = measured[kind]
                rows.append(Row(f'joint_states -> ee_pose {rate} Hz', path.label,
                                percentile(got.latencies, 50), percentile(got.latencies, 99),
                                got.sent / got.span, got.sent, got.lost, got.usage, kind, rate,
                                percentile(got.late, 99)))
                if got.lost:
                    shares = ', '.join(f'{lost} ({100 * other:.0f}%)'
                                       for lost, other in got.losses)
                    notes.append(f'{path.label} at {rate} Hz lost per segment of '
                                 f'{got.sent // TOPIC_SEGMENTS} (CPU share of the others): '
                                 + shares)
        for path in paths.values():
            if path.sink.duplicates or path.sink.strays:
                notes.append(f'{path.label}: {path.sink.duplicates} duplicate and '
                             f'{path.sink.strays} stray poses')
    notes.extend(children.notes)
    return rows


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------

def header() -> str:
    """Versions, DDS settings, CPUs and load."""
    versions = []
    for distribution in ('ros-rclpy', 'ros-rmw-fastrtps-cpp', 'ros-fastrtps'):
        try:
            versions.append(f'{distribution} {importlib.metadata.version(distribution)}')
        except importlib.metadata.PackageNotFoundError:
            versions.append(f'{distribution} (not found)')
    return (f'python {platform.python_version()}, {", ".join(versions)}, '
            f'RMW_IMPLEMENTATION={os.environ.get("RMW_IMPLEMENTATION", "unset")}\n'
            f'ROS_DOMAIN_ID={DOMAIN_ID}, ROS_AUTOMATIC_DISCOVERY_RANGE='
            f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")}; {os.cpu_count()} CPUs, '
            'load average ' + ' '.join(f'{load:.2f}' for load in os.getloadavg()))


def goal(row: Row, bare: Row) -> str:
    """Our goals for a node row and whether the row meets them."""
    ratio_met = row.p50 <= GOAL_RATIO * bare.p50
    parts = [f'p50 <= {GOAL_RATIO:g}x bare {"met" if ratio_met else "NOT met"}']
    if row.hz is not None and row.hz >= LOSSLESS_FROM_HZ:
        parts.append(f'lossless {"met" if row.lost == 0 else "NOT met"}')
    if max(others_share([row.usage]), others_share([bare.usage])) > BUSY_SHARE:
        parts.append('(machine busy)')
    return '; '.join(parts)


def table(rows: list[Row]) -> str:
    """Format the rows, each with its ratio to the bare row of the same exchange."""
    bares = {row.exchange: row for row in rows if row.kind == BARE}
    lines = [f'{"exchange":<33}{"implementation":<23}{"p50 ms":>8}{"p99 ms":>8}{"rate/s":>8}'
             f'{"lost/sent":>11}{"x p50":>7}{"x p99":>7}{"node CPU":>13}{"bench":>7}'
             f'{"other":>7}  goal (node)']
    for row in rows:
        bare, usage = bares[row.exchange], row.usage
        loss = '-' if row.sent is None else f'{row.lost}/{row.sent}'
        goals = goal(row, bare) if row.kind == NODE else ''
        cpu = f'{1e6 * usage.node_s / usage.count:.0f}us {100 * usage.node_s / usage.wall:.0f}%'
        lines.append(
            f'{row.exchange:<33}{row.implementation:<23}{1e3 * row.p50:>8.3f}'
            f'{1e3 * row.p99:>8.3f}{row.rate:>8.0f}{loss:>11}{row.p50 / bare.p50:>7.2f}'
            f'{row.p99 / bare.p99:>7.2f}{cpu:>13}{100 * usage.bench_s / usage.wall:>6.0f}%'
            f'{100 * usage.other_s / usage.wall:>6.0f}%  {goals}'.rstrip())
    return '\n'.join(lines)


def footer(rows: list[Row]) -> str:
    """Say what the columns mean, and give the send loop's figures."""
    sends = ', '.join(f'{row.hz} Hz {row.rate:.0f}/s late p99 {1e3 * row.late_p99:.2f} ms'
                      for row in rows if row.hz is not None and row.kind == NODE)
    steal = max(row.usage.steal_s / row.usage.wall for row in rows)
    return (
        'x p50, x p99: over the bare row of the same exchange. rate: calls/s (one client, '
        f'{SERVICE_BLOCKS} x {SERVICE_BLOCK} calls each),\nor the achieved send rate '
        f'({TOPIC_SEGMENTS} x {TOPIC_SEGMENT_S:g} s each; to fk_node: {sends}).\n'
        "Publisher reliable (a driver's), fk_node/relay subscription best effort depth "
        f'{JOINT_STATE_QOS.depth}, poses reliable depth {POSE_QOS.depth} (as in fk_node).\n'
        'node CPU: the process under test (all threads) per exchange and as a share of one '
        'CPU; bench: this process; other: the rest of the machine\n'
        f'(share of one CPU, over the measured stretches; most stolen by the host: '
        f'{100 * steal:.0f}%).')


def check_environment() -> None:
    """Refuse to run with DDS discovery wider than this host (source tools/env.sh)."""
    scope = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    if scope != 'LOCALHOST' or os.environ.get('ROS_STATIC_PEERS'):
        raise RuntimeError('DDS discovery must stay on localhost between processes: '
                           '. tools/env.sh (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, '
                           f'no ROS_STATIC_PEERS); got {scope!r}')


def _terminate(signum, _frame) -> None:
    raise SystemExit(f'nodes_bench: signal {signum}')


def main() -> None:
    """Run the node benchmark and print its header and table."""
    start = time.perf_counter()
    print('== Node benchmark (bench/nodes_bench.py) ==')
    check_environment()
    print(header())
    previous = signal.signal(signal.SIGTERM, _terminate)
    notes: list = []
    Redo.budget_used = 0
    try:
        rows = service_rows(notes, start) + topic_rows(notes, start)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(table(rows))
    print(footer(rows))
    for note in filter(None, notes):
        print(f'note: {note}')
    print(f'Took {time.perf_counter() - start:.0f} s.')


def role_main(argv: Optional[list] = None) -> int:
    """Run the benchmark, or with ``--role ROLE`` one of its bare processes."""
    parser = argparse.ArgumentParser(description='Node benchmark, or one of its bare processes.')
    parser.add_argument('--role', choices=sorted({**BARE_ROLES, **RUN_NODE_ROLES}))
    args, ros_args = parser.parse_known_args(argv)
    if args.role is None:
        main()
        return 0
    if args.role in BARE_ROLES:
        return bare_rclpy_main(BARE_ROLES[args.role], ros_args)
    return run_node(RUN_NODE_ROLES[args.role], ros_args,
                    events_executor=IKNode.EVENTS_EXECUTOR)


if __name__ == '__main__':
    sys.exit(role_main())
