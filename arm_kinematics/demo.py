"""
``make demo``: the whole picture, over real DDS on this machine.

Starts the mock arm (mock_hardware), fk_node, ik_node (with ``command_on_click``) and
motion_node as their own processes, the installed executables as ``ros2 run`` would start them.
For each target it clicks a point on ``/clicked_point`` (what RViz's Publish Point tool sends):
ik_node sends it to motion_node as a PTP ``move_to`` goal, motion_node plans the motion and
sends the trajectory. The demo waits for the trajectory to run and the arm to settle, and
prints the target, the joints the trajectory ends at, and fk_node's ``/ee_pose`` with the error
in millimetres. An unreachable target is answered by ``/solve_ik`` with its reason and nothing
moves.

Then it identifies the arm: a fresh mock in simulated time (10x real time) and sysid_node,
whose ``/sysid/run_experiments`` action drives the arm through doc/derivation.md's three
experiments and a Fourier excitation, and prints each joint's I, B and G by both methods
beside the mock's true values (read from the running mock) and doc/derivation.md's figures.

Last, the whole arm: ``sysid record --excite`` records the optimised excitation and an unseen
one on the rigid-body mock, and a table shows how well the per-joint and the rigid-body model,
both fitted on the first, predict the torque of the second.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import signal
import sys
import tempfile
import time
from typing import Optional, Sequence

from arm_kinematics.core.config import ConfigError, default_config
from arm_kinematics.core.names import (
    absolute, BASE_FRAME, CLICKED_POINT_TOPIC, EE_POSE_TOPIC, FK_NODE, IK_NODE,
    MOCK_HARDWARE_NODE, MOTION_NODE, MOVE_TO_ACTION, SOLVE_IK_SERVICE, stamp_seconds, SYSID_NODE,
    SYSID_RUN_ACTION, TRAJECTORY_TOPIC)
from arm_kinematics.dynamics.per_joint import ArmDynamics, PARAMETER_NAMES
from arm_kinematics.identification import experiments as ex
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.mock_truth import read_truth
from arm_kinematics.ros.session import ClientTimeout, RosSession
from arm_kinematics_interfaces.action import MoveTo, RunExperiments
from arm_kinematics_interfaces.srv import SolveIK
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from trajectory_msgs.msg import JointTrajectory

# Tool targets in base_link [m], tool pointing down; the last one is out of reach.
TARGETS = (
    (0.25, 0.05, 0.05),
    (0.15, -0.20, 0.10),
    (-0.20, 0.15, 0.02),
    (0.30, 0.10, 0.20),
    (0.80, 0.00, 0.10),
)
# Clicks move the arm through motion_node (ik_node's command_on_click sends it move_to goals).
NODES = (
    (MOCK_HARDWARE_NODE, ()),
    (FK_NODE, ()),
    (IK_NODE, ('-p', 'command_on_click:=true')),
    (MOTION_NODE, ()),
)
IDENTIFICATION_NODES = (
    (MOCK_HARDWARE_NODE, ('-p', 'use_sim_time:=true', '-p', 'real_time_factor:=10.0')),
    (SYSID_NODE, ('-p', 'use_sim_time:=true')),
)
WHOLE_ARM_NODES = (
    (MOCK_HARDWARE_NODE, ('-p', 'use_sim_time:=true', '-p', 'real_time_factor:=10.0')),
)
# Seeds of the whole arm's excitation: the one fitted, the unseen one predicted.
WHOLE_ARM_SEEDS = (0, 7)
# The joint doc/derivation.md identifies.
IDENTIFIED_JOINT = 'shoulder'
# Wall time the experiments may take [s] (about 10 s at 10x real time).
IDENTIFY_TIMEOUT_S = 180.0
# Deadlines [s]: the nodes up and talking; the arm settled; a node's clean exit.
START_TIMEOUT_S = 20.0
SETTLE_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 5.0
# A click is sent again this often until motion_node's trajectory comes [s]: ik_node drops
# (and warns of) a click while it has not yet discovered motion_node.
CLICK_PERIOD_S = 1.0
# Settled: the tool moved less than this over SETTLE_WINDOW_S [m].
SETTLE_MOTION_M = 1e-6
SETTLE_WINDOW_S = 0.3
# A reached target is within this of the point [mm] (the mock's controller settles to 1 mrad).
REACHED_MM = 1.0


class Demo:
    """The demo's ROS side: a client of the four nodes."""

    def __init__(self, ros: RosSession) -> None:
        self.ros = ros
        self.solve = ros.client(SolveIK, SOLVE_IK_SERVICE)
        self.move = ros.action_client(MoveTo, MOVE_TO_ACTION)
        self.clicks = ros.node.create_publisher(PointStamped, CLICKED_POINT_TOPIC, 10)
        self.poses = ros.collect(PoseStamped, EE_POSE_TOPIC)
        self.trajectories = ros.collect(JointTrajectory, TRAJECTORY_TOPIC)

    def wait_until_up(self) -> None:
        """Wait until poses flow, ik_node hears clicks and answers, motion_node serves move_to."""
        if not self.ros.spin_until(lambda: len(self.poses) > 0, START_TIMEOUT_S):
            raise ClientTimeout(
                f'no {absolute(EE_POSE_TOPIC)}: mock_hardware or fk_node did not come up')
        if not self.ros.spin_until(lambda: self.clicks.get_subscription_count() > 0,
                                   START_TIMEOUT_S):
            raise ClientTimeout(f'ik_node did not subscribe to {absolute(CLICKED_POINT_TOPIC)}')
        if not self.ros.spin_until(self.solve.service_is_ready, START_TIMEOUT_S):
            raise ClientTimeout(f'ik_node does not serve {absolute(SOLVE_IK_SERVICE)}')
        if not self.ros.spin_until(self.move.server_is_ready, START_TIMEOUT_S):
            raise ClientTimeout(f'motion_node does not serve {absolute(MOVE_TO_ACTION)}')

    def settled_pose(self) -> Optional[PoseStamped]:
        """Wait until the tool stops moving; the last pose, or None at the deadline."""
        deadline = time.monotonic() + SETTLE_TIMEOUT_S
        while time.monotonic() < deadline:
            start = len(self.poses)
            self.ros.spin_until(lambda: False, SETTLE_WINDOW_S)
            window = self.poses[start:]
            if len(window) > 1 and max(distance(p, window[-1]) for p in window) < SETTLE_MOTION_M:
                return window[-1]
        return None

    def click(self, target: tuple[float, float, float]) -> tuple[str, bool]:
        """Click one target and describe the outcome; (line, reached)."""
        where = ' '.join(f'{v:6.3f}' for v in target)
        answer = self.ros.call(self.solve, SolveIK.Request(
            target=Point(x=target[0], y=target[1], z=target[2])), START_TIMEOUT_S)
        if not answer.success:
            return f'{where}  no solution, the arm stays: {answer.message}', True
        planned = len(self.trajectories)
        click = PointStamped(point=Point(x=target[0], y=target[1], z=target[2]))
        click.header.frame_id = BASE_FRAME
        if not self.ros.publish_until(self.clicks, click,
                                      lambda: len(self.trajectories) > planned,
                                      period=CLICK_PERIOD_S, timeout=START_TIMEOUT_S):
            return f"{where}  motion_node planned nothing (see ik_node's log)", False
        trajectory = self.trajectories[-1]
        # The motion's end (stamps of the joint states' clock), then the arm settled.
        end = (stamp_seconds(trajectory.header.stamp)
               + stamp_seconds(trajectory.points[-1].time_from_start))
        if not self.ros.spin_until(
                lambda: stamp_seconds(self.poses[-1].header.stamp) >= end, SETTLE_TIMEOUT_S):
            return f'{where}  the motion did not end within {SETTLE_TIMEOUT_S:g} s', False
        pose = self.settled_pose()
        if pose is None:
            return f'{where}  the arm did not settle within {SETTLE_TIMEOUT_S:g} s', False
        p = pose.pose.position
        error_mm = 1e3 * math.dist((p.x, p.y, p.z), target)
        solution = ' '.join(f'{v:6.3f}' for v in trajectory.points[-1].positions)
        reached = ' '.join(f'{v:6.3f}' for v in (p.x, p.y, p.z))
        return f'{where}  {solution}  {reached}  {error_mm:8.1e} mm', error_mm <= REACHED_MM


@dataclasses.dataclass(frozen=True)
class ComparisonRow:
    """One parameter of one joint: the truth, doc/derivation.md's figure, both estimates."""

    joint: str
    parameter: str            # one of PARAMETER_NAMES[:4]
    true: float
    derivation: Optional[float]   # the seed's table (the shoulder's I, B, G), else None
    experiments: float
    least_squares: float

    @property
    def errors(self) -> tuple[float, float]:
        """Return the experiments' and least squares' errors: relative, or absolute at 0."""
        scale = abs(self.true) or 1.0
        return ((self.experiments - self.true) / scale, (self.least_squares - self.true) / scale)


def comparison_rows(response: RunExperiments.Result, truth: ArmDynamics,
                    joint_names: Optional[Sequence[str]] = None) -> list[ComparisonRow]:
    """
    Return a run's estimates beside the truth and doc/derivation.md, a row per joint and parameter.

    ``truth``: e.g. :meth:`~arm_kinematics.ros.mock_truth.MockTruth.per_joint` of the mock, in
    ``joint_names`` order (default: the packaged arm's). Rows for the joints the run answered,
    then I, B, gc, gs; a joint missing from one table gives NaN there.
    """
    joint_names = list(joint_names or default_config().joint_names)
    tables = [{joint.joint_name: joint for joint in table.joints}
              for table in (response.experiments, response.least_squares)]
    answered = response.experiments.joints or response.least_squares.joints
    rows = []
    for name in (joint.joint_name for joint in answered):
        for parameter in PARAMETER_NAMES[:4]:
            estimates = [getattr(t[name], parameter) if name in t else math.nan for t in tables]
            rows.append(ComparisonRow(
                name, parameter, getattr(truth, parameter)[joint_names.index(name)],
                ex.DERIVATION_TABLE.get(name, {}).get(parameter), *estimates))
    return rows


def format_comparison(rows: Sequence[ComparisonRow]) -> str:
    """Return the rows as a text table: errors relative, or absolute [N m] where truth is 0."""
    lines = [f'{"joint":<12} {"parameter":<12} {"true":>10} {"derivation":>10} '
             f'{"experiments":>12} {"error":>9} {"least sq.":>10} {"error":>9}']
    for row in rows:
        derivation = '' if row.derivation is None else f'{row.derivation:.6g}'
        e, f = row.errors
        kind = '%' if row.true else ''
        lines.append(f'{row.joint:<12} {row.parameter:<12} {row.true:>10.6g} {derivation:>10} '
                     f'{row.experiments:>12.6g} {_error(e, kind):>9} {row.least_squares:>10.6g} '
                     f'{_error(f, kind):>9}')
    return '\n'.join(lines)


def _error(value: float, kind: str) -> str:
    return f'{100 * value:+.2f} %' if kind else f'{value:+.1e}'


def distance(a: PoseStamped, b: PoseStamped) -> float:
    """Distance between two poses' positions [m]."""
    p, q = a.pose.position, b.pose.position
    return math.dist((p.x, p.y, p.z), (q.x, q.y, q.z))


def stop_nodes(children: list[Child]) -> None:
    """Ctrl-C every node at once, then wait for each; kill what does not stop."""
    for child in children:
        if child.alive():
            child.process.send_signal(signal.SIGINT)
    for child in children:        # one signal each: a second one could land mid-shutdown
        if not child.wait(STOP_TIMEOUT_S):
            child.kill()


def move_the_arm(ros: RosSession) -> int:
    """Click each target; returns the number of targets not reached."""
    demo = Demo(ros)
    demo.wait_until_up()
    print(f'{"target [m]":<20}  {"joints planned [rad]":<34}  '
          f'{absolute(EE_POSE_TOPIC) + " settled [m]":<20}  error')
    failures = 0
    for target in TARGETS:
        line, reached = demo.click(target)
        print(line, flush=True)
        failures += not reached
    return failures


def identify_the_arm(ros: RosSession) -> int:
    """
    Run doc/derivation.md's protocol on the shoulder of the physical (rigid-body) mock.

    The shoulder moves alone, the others held at the hold pose (every joint at 0); prints its
    figures by both methods beside the truth there (holding torque, B, M_11 + armature) and the
    derivation's. 1 on failure.
    """
    print('\nidentification: sysid_node drives the rigid-body mock (sim time, 10x) through the '
          "derivation's experiments, the shoulder alone, the other joints held", flush=True)
    answer = ros.call_action(ros.action_client(RunExperiments, SYSID_RUN_ACTION),
                             RunExperiments.Goal(joints=[IDENTIFIED_JOINT]),
                             timeout=IDENTIFY_TIMEOUT_S)
    response = answer.result if answer is not None else None
    if response is None or not response.success:
        print('identification failed: '
              + (response.message if response else 'goal rejected (a run is going on)'))
        return 1
    try:
        truth = read_truth(ros, default_config()).per_joint(default_config())
    except ConfigError as error:
        print(f'demo: {error}', file=sys.stderr)
        return 1
    print(format_comparison(comparison_rows(response, truth)))
    print('(true: the arm at the hold pose, each joint alone: I = M_ii + armature, G = g(q); '
          'derivation: the handwritten figures, G as a magnitude; error: relative, or absolute '
          "[N m] where the truth is 0; the experiments' I runs high by about B/I x window/2, "
          "the method's own bias)")
    return 0


def identify_the_whole_arm(ros: RosSession) -> int:
    """
    Identify the whole arm on the rigid-body mock, then predict a motion it has not seen.

    ``sysid record --excite`` plays the whole arm's optimised excitation (two periods, sim
    time) into a bag, then another design into a second bag; both models are fitted on the
    first and predict the torque of the second. Prints the error of each per joint. 1 on
    failure.
    """
    from arm_kinematics.cli import main as cli
    from arm_kinematics.identification import rigid_body as rb
    from arm_kinematics.identification.model_file import from_fit, validation
    from arm_kinematics.identification.per_joint import fit_log
    from arm_kinematics.logs.joint_log import LogError, read_log

    print('\nthe whole arm: sysid record --excite plays the optimised excitation on the '
          'rigid-body mock (sim time, 10x), then an unseen one; each model fitted on the first '
          'predicts the second', flush=True)
    with tempfile.TemporaryDirectory() as folder:
        paths = [pathlib.Path(folder) / f'{name}.mcap' for name in ('train', 'unseen')]
        for path, seed in zip(paths, WHOLE_ARM_SEEDS):
            code = cli.main(['sysid', 'record', str(path), '--excite', '--seed', str(seed),
                             '--timeout', str(START_TIMEOUT_S)])
            if code != 0:
                print(f'demo: sysid record --excite exited with {code}', file=sys.stderr)
                return 1
        try:
            train, unseen = (read_log(path) for path in paths)
            rigid = rb.fit_rigid_body(train)
            models = {'per joint': from_fit(fit_log(train)), 'rigid body': from_fit(rigid)}
            checked = {name: validation(model.predict(unseen), unseen.effort,
                                        unseen.joint_names) for name, model in models.items()}
        except LogError as error:
            print(f'demo: {error}', file=sys.stderr)
            return 1
    print(f'{"joint":<12} {"torque RMS [N m]":>17}   error on the unseen motion (RMSE / RMS)')
    print(f'{"":<12} {"":>17}   {"per joint":>10} {"rigid body":>11}')
    for joint in unseen.joint_names:
        rows = [checked[name][joint] for name in ('per joint', 'rigid body')]
        print(f'{joint:<12} {rows[0]["rms"]:>17.3f}   {rows[0]["ratio"]:>10.2%} '
              f'{rows[1]["ratio"]:>11.2%}')
    print(f'(rigid body: {rigid.base.count} base parameters, condition {rigid.condition:.3g}; '
          "per joint: the derivation's model by least squares, each joint alone, which warns "
          'of the coupling it cannot hold)')
    return 0


def run_with(nodes, job) -> int:
    """Start ``nodes``, run ``job(ros)``, stop them; returns the failures counted."""
    children = [Child.node(name, *args) for name, args in nodes]
    failures = 0
    try:
        with RosSession('arm_kinematics_demo') as ros:
            failures += job(ros)
    except ClientTimeout as error:
        print(f'demo: {error}', file=sys.stderr)
        failures += 1
    finally:
        stop_nodes(children)
    for child in children:
        errors = child.stderr()
        if child.returncode != 0 or 'Traceback' in errors:
            print(f'demo: {child.label} exited with {child.returncode}:\n{errors}',
                  file=sys.stderr)
            failures += 1
        child.close()
    return failures


def main() -> int:
    """Run the demo; exit 0 when every reachable target was reached and the arm identified."""
    print('arm_kinematics demo: mock_hardware + fk_node + ik_node + motion_node over DDS '
          '(localhost only)')
    try:
        failures = run_with(NODES, move_the_arm)
        failures += run_with(IDENTIFICATION_NODES, identify_the_arm)
        failures += run_with(WHOLE_ARM_NODES, identify_the_whole_arm)
    except KeyboardInterrupt:
        return 1
    print('demo: done' if not failures else f'demo: {failures} problem(s)')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
