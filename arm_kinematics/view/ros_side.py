"""
The browser view's ROS side: one rclpy node, spun in a thread of its own.

:class:`ViewNode` subscribes ``joint_states`` and ``ee_pose`` (best effort, depth 1: only the
newest matters), ``sysid/estimates`` and ``robot_description`` (reliable, transient local, as
published) and ``joint_trajectory_controller/joint_trajectory`` (the planned motions, whoever
sends them); calls ``solve_ik`` with at most one call in flight (the newest target waits, older
ones are dropped); sends ``move_to`` goals to motion_node, one at a time
(:class:`~arm_kinematics.view.state.MoveGate`: a new target cancels the running goal and is
sent once it has ended); publishes the joint sliders' position commands on
``forward_position_controller/commands``. Its callbacks only store the newest message
(:class:`~arm_kinematics.view.state.Latest`): the page reads them at its display rate, so a
1 kHz stream is decimated, never queued. Requests from the page's threads reach the node
through a guard condition; nothing here blocks them.

It waits for what it calls: while ``solve_ik`` is not there the newest target waits (the page
says so) and is sent when the service appears; ``move_to``'s readiness is kept for the page,
which enables Move only then. A client's first ``solve_ik`` call unanswered after
RESEND_AFTER_S is sent once more, as :meth:`~arm_kinematics.ros.session.RosSession.call` does
(right after discovery the server may drop its answer).

:class:`RosThread` is a :class:`~arm_kinematics.ros.session.RosSession` whose node is the
ViewNode, spun in a thread of its own; it stops in well under a second.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Optional, Sequence

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.names import (
    EE_POSE_TOPIC, JOINT_STATES_TOPIC, MOVE_TO_ACTION, POSITION_COMMAND_TOPIC,
    ROBOT_DESCRIPTION_TOPIC, SOLVE_IK_SERVICE, SYSID_ESTIMATES_TOPIC, SYSID_TORQUE_TOPIC,
    TRAJECTORY_TOPIC)
from arm_kinematics.ros.common import COMMAND_QOS, LATCHED_QOS, SERVICE_CLIENT_QOS
from arm_kinematics.ros.messages import error_code_name
from arm_kinematics.ros.session import RESEND_AFTER_S, RosSession
from arm_kinematics.view.state import (
    Freshness, IKAnswer, IKRequest, Latest, MoveGate, MoveReport, MoveRequest, OneInFlight,
    WAITING)
from arm_kinematics_interfaces.action import MoveTo
from arm_kinematics_interfaces.msg import DynamicsEstimates, TorqueComparison
from arm_kinematics_interfaces.srv import SolveIK
from geometry_msgs.msg import Point, PoseStamped
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

# Streams shown at the display rate: the newest sample only.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
# A stream counts as stale after this long without a message [s] (fk_node's stale_timeout).
STALE_AFTER_S = 0.5
# A solve_ik call without an answer after this long is given up [s].
IK_TIMEOUT_S = 2.0
# A move_to goal whose server has not answered it (accepted or not) after this long, or
# whose server is gone this long, is given up [s].
GOAL_TIMEOUT_S = 5.0
# How often the node looks at its servers' readiness and at overdue answers [s].
CHECK_PERIOD_S = 0.1


class ViewNode(Node):
    """The page's node: the newest of each stream, one IK call and one goal at a time."""

    def __init__(self, arm: ArmConfig, name: str = 'arm_kinematics_view',
                 **node_options) -> None:
        super().__init__(name, **node_options)
        self.arm = arm
        self.joint_states: Latest[tuple[float, JointState]] = Latest()
        self.ee_pose: Latest[tuple[float, PoseStamped]] = Latest()
        self.estimates: Latest[DynamicsEstimates] = Latest()
        self.torque: Latest[TorqueComparison] = Latest()
        self.description: Latest[str] = Latest()
        self.trajectories: Latest[JointTrajectory] = Latest()
        self.ik_answers: Latest[IKAnswer] = Latest()
        self.move_reports: Latest[MoveReport] = Latest()
        self.joint_freshness = Freshness(JOINT_STATES_TOPIC, STALE_AFTER_S)
        self.pose_freshness = Freshness(EE_POSE_TOPIC, STALE_AFTER_S)
        # Whether solve_ik and move_to have a server now (looked at every CHECK_PERIOD_S).
        self.ik_ready = False
        self.move_ready = False
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state, LATEST_QOS)
        self.create_subscription(PoseStamped, EE_POSE_TOPIC, self.on_pose, LATEST_QOS)
        self.create_subscription(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, self.estimates.put,
                                 LATCHED_QOS)
        self.create_subscription(TorqueComparison, SYSID_TORQUE_TOPIC, self.torque.put,
                                 LATEST_QOS)
        self.create_subscription(String, ROBOT_DESCRIPTION_TOPIC,
                                 lambda message: self.description.put(message.data), LATCHED_QOS)
        self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, self.trajectories.put,
                                 COMMAND_QOS)
        self.ik_client = self.create_client(SolveIK, SOLVE_IK_SERVICE,
                                            qos_profile=SERVICE_CLIENT_QOS)
        self.move_client = ActionClient(self, MoveTo, MOVE_TO_ACTION)
        self.command_publisher = self.create_publisher(
            Float64MultiArray, POSITION_COMMAND_TOPIC, COMMAND_QOS)
        self._ik_gate: OneInFlight[IKRequest] = OneInFlight()
        self._ik_requests: Latest[IKRequest] = Latest()
        self._ik_waiting: Optional[IKRequest] = None       # held until solve_ik appears
        self._ik_answered = False                          # the client has had an answer
        self._in_flight: Optional[tuple[IKRequest, float, list]] = None   # futures
        self._move_gate = MoveGate()
        self._move_requests: Latest[MoveRequest] = Latest()
        self._stop_requests: Latest[bool] = Latest()
        self._goal: Optional[_Goal] = None                 # the goal out, if any
        self._commands: Latest[tuple[float, ...]] = Latest()
        self.commands_sent = 0
        self._wake = self.create_guard_condition(self._on_wake)
        self.create_timer(CHECK_PERIOD_S, self._on_check)

    def destroy_node(self) -> None:
        """Destroy the action client, then the node (a node leaves its action clients)."""
        self.move_client.destroy()
        super().destroy_node()

    # --- streams (the executor's thread) -------------------------------------------------------

    def on_joint_state(self, message: JointState) -> None:
        """Keep the newest joint state (no work here: the page decimates)."""
        now = time.monotonic()
        self.joint_freshness.seen(now)
        self.joint_states.put((now, message))

    def on_pose(self, message: PoseStamped) -> None:
        """Keep the newest tool pose."""
        now = time.monotonic()
        self.pose_freshness.seen(now)
        self.ee_pose.put((now, message))

    # --- requests from any thread ------------------------------------------------------------

    def request_ik(self, request: IKRequest) -> None:
        """Ask for a solution; the answer arrives in ``ik_answers`` (never blocks)."""
        self._ik_requests.put(request)
        self._wake.trigger()

    def move_to(self, request: MoveRequest) -> None:
        """Send a move_to goal (replacing the running one); reports in ``move_reports``."""
        self._move_requests.put(request)
        self._wake.trigger()

    def stop_move(self) -> None:
        """Cancel the running move_to goal (the arm stops along its path) and any waiting."""
        self._stop_requests.put(True)
        self._wake.trigger()

    def command(self, positions: Sequence[float]) -> None:
        """Command joint positions [rad] in the arm's joint order (a position step)."""
        if len(positions) != len(self.arm.joint_names):
            raise ValueError(f'{len(positions)} positions for {len(self.arm.joint_names)} joints')
        self._commands.put(tuple(float(v) for v in positions))
        self._wake.trigger()

    # --- the executor's thread ---------------------------------------------------------------

    def _on_wake(self) -> None:
        command = self._commands.take()
        if command is not None:
            self.command_publisher.publish(Float64MultiArray(data=list(command)))
            self.commands_sent += 1
        if self._stop_requests.take():
            self._do(self._move_gate.stop())
        move = self._move_requests.take()
        if move is not None:
            if self.move_client.server_is_ready():
                self._do(self._move_gate.offer(move))
            else:
                self.move_reports.put(MoveReport(move, 'unavailable'))
        request = self._ik_requests.take()
        if request is not None:
            to_send = self._ik_gate.offer(request)
            if to_send is not None:
                self._send(to_send)

    def _on_check(self) -> None:
        self.ik_ready = self.ik_client.service_is_ready()
        self.move_ready = self.move_client.server_is_ready()
        if self._ik_waiting is not None and self.ik_ready:
            request, self._ik_waiting = self._ik_waiting, None
            self._send(request)
        self._check_ik_timeout()
        self._check_goal()

    # --- solve_ik ------------------------------------------------------------------------------

    def _send(self, request: IKRequest) -> None:
        if not self.ik_client.service_is_ready():
            self._ik_waiting = request          # the gate stays busy: newer ones replace it
            self.ik_answers.put(IKAnswer(
                request, False, WAITING,
                f'{SOLVE_IK_SERVICE} is not available yet: is ik_node running? The target is '
                'sent when it appears', None, 0.0))
            return
        self._in_flight = (request, time.monotonic(), [self._call(request)])

    def _call(self, request: IKRequest):
        x, y, z = request.target
        message = SolveIK.Request(target=Point(x=x, y=y, z=z), pitch=request.pitch,
                                  roll=request.roll)
        if request.seed is not None:
            message.seed = JointState(name=list(self.arm.joint_names),
                                      position=list(request.seed))
        future = self.ik_client.call_async(message)
        future.add_done_callback(lambda f, r=request: self._on_answer(r, f))
        return future

    def _on_answer(self, request: IKRequest, future) -> None:
        if self._in_flight is None or self._in_flight[0] is not request:
            return                                          # given up already, or answered
        _, started, futures = self._in_flight
        self._in_flight = None
        self._ik_answered = True
        for other in futures:
            if other is not future:
                self.ik_client.remove_pending_request(other)
        seconds = time.monotonic() - started
        try:
            response = future.result()
        except Exception as error:   # noqa: B902 - an answer that failed is still an answer
            self.ik_answers.put(IKAnswer(request, False, 'CALL_FAILED', repr(error), None,
                                         seconds))
        else:
            self.ik_answers.put(self._answer(request, response, seconds))
        self._next_ik()

    def _next_ik(self) -> None:
        following = self._ik_gate.done()
        if following is not None:
            self._send(following)

    def _answer(self, request: IKRequest, response: SolveIK.Response,
                seconds: float) -> IKAnswer:
        code = error_code_name(SolveIK.Response, response.error_code)
        if not response.success:
            return IKAnswer(request, False, code, response.message, None, seconds)
        try:
            q = select_positions(response.joint_names, response.positions,
                                 self.arm.joint_names)
        except JointStateError as error:
            return IKAnswer(request, False, 'BAD_ANSWER', f'the solution: {error}', None,
                            seconds)
        return IKAnswer(request, True, code, '', tuple(q.tolist()), seconds)

    def _check_ik_timeout(self) -> None:
        if self._in_flight is None:
            return
        request, started, futures = self._in_flight
        waited = time.monotonic() - started
        if not self._ik_answered and len(futures) == 1 and waited >= RESEND_AFTER_S:
            futures.append(self._call(request))       # see the module docstring
            return
        if waited < IK_TIMEOUT_S + (RESEND_AFTER_S if len(futures) > 1 else 0.0):
            return
        self._in_flight = None
        for future in futures:
            self.ik_client.remove_pending_request(future)
        self.ik_answers.put(IKAnswer(request, False, 'TIMEOUT',
                                     f'no answer from {SOLVE_IK_SERVICE} within '
                                     f'{waited:.1f} s', None, waited))
        self._next_ik()

    # --- move_to -------------------------------------------------------------------------------

    def _do(self, action) -> None:
        """Carry out what the move gate said: send a request, or cancel the goal out."""
        if action is None:
            return
        what, request = action
        if what == 'send':
            self._send_goal(request)
            return
        goal = self._goal
        if goal is None or goal.handle is None:
            return
        goal.handle.cancel_goal_async()
        replaced = self._move_gate.waiting is not None
        self._report(goal, dataclasses.replace(
            goal.report, phase='replaced' if replaced else 'cancelling'))

    def _send_goal(self, request: MoveRequest) -> None:
        x, y, z = request.target
        message = MoveTo.Goal(target=Point(x=x, y=y, z=z), pitch=request.pitch,
                              roll=request.roll, motion=getattr(MoveTo.Goal, request.motion),
                              velocity_scaling=request.velocity_scaling)
        goal = _Goal(request, time.monotonic())
        self._goal = goal
        self._report(goal, MoveReport(request, 'sent'))
        future = self.move_client.send_goal_async(
            message, feedback_callback=lambda m, g=goal: self._on_feedback(g, m.feedback))
        future.add_done_callback(lambda f, g=goal: self._on_goal_response(g, f))

    def _report(self, goal: '_Goal', report: MoveReport) -> None:
        goal.report = report
        self.move_reports.put(report)

    def _on_goal_response(self, goal: '_Goal', future) -> None:
        if goal is not self._goal:
            return                                          # given up already
        try:
            handle = future.result()
        except Exception as error:   # noqa: B902 - reported, and the next one may go
            self._end_goal(goal, MoveReport(goal.request, 'ended', code='CALL_FAILED',
                                            message=repr(error)))
            return
        if not handle.accepted:
            self._goal = None
            self._report(goal, MoveReport(goal.request, 'rejected'))
            self._do(self._move_gate.rejected())
            return
        goal.handle = handle
        handle.get_result_async().add_done_callback(lambda f, g=goal: self._on_result(g, f))
        self._do(self._move_gate.accepted())

    def _on_feedback(self, goal: '_Goal', feedback) -> None:
        if goal is not self._goal:
            return
        phase = goal.report.phase if goal.report.phase in ('cancelling', 'replaced') else 'moving'
        self._report(goal, dataclasses.replace(
            goal.report, phase=phase, progress=float(feedback.progress),
            tracking_error=float(feedback.tracking_error)))

    def _on_result(self, goal: '_Goal', future) -> None:
        if goal is not self._goal:
            return
        try:
            result = future.result().result
        except Exception as error:   # noqa: B902 - reported, and the next one may go
            report = MoveReport(goal.request, 'ended', code='CALL_FAILED', message=repr(error))
        else:
            report = MoveReport(
                goal.request, 'ended', success=result.success,
                code=error_code_name(MoveTo.Result, result.error_code), message=result.message,
                progress=goal.report.progress, tracking_error=goal.report.tracking_error,
                position_error=result.position_error, duration=result.duration)
        self._end_goal(goal, report)

    def _end_goal(self, goal: '_Goal', report: MoveReport) -> None:
        self._goal = None
        self._report(goal, report)
        self._do(self._move_gate.ended())

    def _check_goal(self) -> None:
        """Give up a goal whose server did not answer it, or went away (GOAL_TIMEOUT_S)."""
        goal = self._goal
        if goal is None:
            return
        now = time.monotonic()
        if self.move_ready:
            goal.server_seen = now
        if goal.handle is None and now - goal.sent > GOAL_TIMEOUT_S:
            why = f'{MOVE_TO_ACTION} did not answer the goal within {GOAL_TIMEOUT_S:g} s'
        elif now - goal.server_seen > GOAL_TIMEOUT_S:
            why = f'{MOVE_TO_ACTION} went away before the goal ended: is motion_node running?'
        else:
            return
        self._end_goal(goal, MoveReport(goal.request, 'ended', code='NO_ANSWER', message=why))


class _Goal:
    """The move_to goal out: its request, handle (once accepted), latest report, times [s]."""

    def __init__(self, request: MoveRequest, sent: float) -> None:
        self.request = request
        self.handle = None
        self.report = MoveReport(request, 'sent')
        self.sent = self.server_seen = sent


class RosThread:
    """
    A :class:`~arm_kinematics.ros.session.RosSession` whose node is a :class:`ViewNode`.

    The session spins in a daemon thread. SIGINT stays with the process (the CLI handles it);
    :meth:`stop` ends the thread within about the session's ``SPIN_STEP_S`` and shuts the
    context down.
    """

    def __init__(self, arm: ArmConfig, domain_id: Optional[int] = None) -> None:
        # The node is named arm_kinematics_view_<pid>: several views may run at once.
        self.session = RosSession('arm_kinematics_view', domain_id=domain_id,
                                  signal_handlers=False,
                                  node_class=functools.partial(ViewNode, arm))
        self.node: ViewNode = self.session.node

    @property
    def error(self) -> Optional[BaseException]:
        """Return what ended the thread early, if anything (None while it spins)."""
        return self.session.spin_error

    def start(self) -> 'RosThread':
        """Start spinning; returns self."""
        self.session.spin_in_thread('view-ros')
        return self

    def alive(self) -> bool:
        """Return True while the thread spins."""
        return self.session.spinning()

    def stop(self) -> None:
        """Stop the thread, destroy the node and shut the context down."""
        self.session.close()
