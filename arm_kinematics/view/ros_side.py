"""
The browser view's ROS side: one rclpy node, spun in a thread of its own.

:class:`ViewNode` subscribes ``joint_states`` and ``ee_pose`` (best effort, depth 1: only the
newest matters), ``sysid/estimates`` and ``robot_description`` (reliable, transient local, as
published); calls ``solve_ik`` with at most one call in flight (the newest target waits, older
ones are dropped); publishes position commands on ``forward_position_controller/commands`` or a
one-point trajectory on ``joint_trajectory_controller/joint_trajectory``. Its callbacks only
store the newest message (:class:`~arm_kinematics.view.state.Latest`): the page reads them at
its display rate, so a 1 kHz stream is decimated, never queued. Requests from the page's
threads reach the node through a guard condition; nothing here blocks them.

:class:`RosThread` is a :class:`~arm_kinematics.ros.session.RosSession` whose node is the
ViewNode, spun in a thread of its own; it stops in well under a second.
"""

from __future__ import annotations

import functools
import time
from typing import Optional, Sequence

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.names import (
    EE_POSE_TOPIC, JOINT_STATES_TOPIC, POSITION_COMMAND_TOPIC, ROBOT_DESCRIPTION_TOPIC,
    SOLVE_IK_SERVICE, SYSID_ESTIMATES_TOPIC, SYSID_TORQUE_TOPIC, TRAJECTORY_TOPIC)
from arm_kinematics.ros.common import COMMAND_QOS, LATCHED_QOS, SERVICE_CLIENT_QOS
from arm_kinematics.ros.messages import error_code_name, move_trajectory
from arm_kinematics.ros.session import RosSession
from arm_kinematics.view.state import Freshness, IKAnswer, IKRequest, Latest, OneInFlight
from arm_kinematics_interfaces.msg import DynamicsEstimates, TorqueComparison
from arm_kinematics_interfaces.srv import SolveIK
from geometry_msgs.msg import Point, PoseStamped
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
# Time given to a Move sent as a trajectory [s].
TRAJECTORY_DURATION_S = 2.0


class ViewNode(Node):
    """The page's node: the newest of each stream, one IK call at a time, commands."""

    def __init__(self, arm: ArmConfig, name: str = 'arm_kinematics_view',
                 **node_options) -> None:
        super().__init__(name, **node_options)
        self.arm = arm
        self.joint_states: Latest[tuple[float, JointState]] = Latest()
        self.ee_pose: Latest[tuple[float, PoseStamped]] = Latest()
        self.estimates: Latest[DynamicsEstimates] = Latest()
        self.torque: Latest[TorqueComparison] = Latest()
        self.description: Latest[str] = Latest()
        self.ik_answers: Latest[IKAnswer] = Latest()
        self.joint_freshness = Freshness(JOINT_STATES_TOPIC, STALE_AFTER_S)
        self.pose_freshness = Freshness(EE_POSE_TOPIC, STALE_AFTER_S)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state, LATEST_QOS)
        self.create_subscription(PoseStamped, EE_POSE_TOPIC, self.on_pose, LATEST_QOS)
        self.create_subscription(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, self.estimates.put,
                                 LATCHED_QOS)
        self.create_subscription(TorqueComparison, SYSID_TORQUE_TOPIC, self.torque.put,
                                 LATEST_QOS)
        self.create_subscription(String, ROBOT_DESCRIPTION_TOPIC,
                                 lambda message: self.description.put(message.data), LATCHED_QOS)
        self.ik_client = self.create_client(SolveIK, SOLVE_IK_SERVICE,
                                            qos_profile=SERVICE_CLIENT_QOS)
        self.command_publisher = self.create_publisher(
            Float64MultiArray, POSITION_COMMAND_TOPIC, COMMAND_QOS)
        self.trajectory_publisher = self.create_publisher(
            JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
        self._ik_gate: OneInFlight[IKRequest] = OneInFlight()
        self._ik_requests: Latest[IKRequest] = Latest()
        self._commands: Latest[tuple[str, tuple[float, ...]]] = Latest()
        self._in_flight: Optional[tuple[IKRequest, float, object]] = None
        self.commands_sent = 0
        self._wake = self.create_guard_condition(self._on_wake)
        self.create_timer(0.1, self._check_timeout)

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

    def command(self, positions: Sequence[float], kind: str = 'position') -> None:
        """Command joint positions [rad] in the arm's joint order: kind position or trajectory."""
        if kind not in ('position', 'trajectory'):
            raise ValueError(f'unknown command kind {kind!r}')
        if len(positions) != len(self.arm.joint_names):
            raise ValueError(f'{len(positions)} positions for {len(self.arm.joint_names)} joints')
        self._commands.put((kind, tuple(float(v) for v in positions)))
        self._wake.trigger()

    # --- the executor's thread ---------------------------------------------------------------

    def _on_wake(self) -> None:
        command = self._commands.take()
        if command is not None:
            self._publish_command(*command)
        request = self._ik_requests.take()
        if request is not None:
            to_send = self._ik_gate.offer(request)
            if to_send is not None:
                self._send(to_send)

    def _publish_command(self, kind: str, positions: tuple[float, ...]) -> None:
        if kind == 'position':
            self.command_publisher.publish(Float64MultiArray(data=list(positions)))
        else:
            self.trajectory_publisher.publish(
                move_trajectory(self.arm.joint_names, positions, TRAJECTORY_DURATION_S))
        self.commands_sent += 1

    def _send(self, request: IKRequest) -> None:
        while request is not None:
            if self.ik_client.service_is_ready():
                x, y, z = request.target
                message = SolveIK.Request(target=Point(x=x, y=y, z=z), pitch=request.pitch,
                                          roll=request.roll)
                if request.seed is not None:
                    message.seed = JointState(name=list(self.arm.joint_names),
                                              position=list(request.seed))
                future = self.ik_client.call_async(message)
                self._in_flight = (request, time.monotonic(), future)
                future.add_done_callback(lambda f, r=request: self._on_answer(r, f))
                return
            self.ik_answers.put(IKAnswer(
                request, False, 'NO_SERVICE',
                f'{SOLVE_IK_SERVICE} is not available: is ik_node running?', None, 0.0))
            request = self._ik_gate.done()

    def _on_answer(self, request: IKRequest, future) -> None:
        if self._in_flight is None or self._in_flight[0] is not request:
            return                                          # given up already (timeout)
        started = self._in_flight[1]
        self._in_flight = None
        seconds = time.monotonic() - started
        try:
            response = future.result()
        except Exception as error:   # noqa: B902 - an answer that failed is still an answer
            self.ik_answers.put(IKAnswer(request, False, 'CALL_FAILED', repr(error), None,
                                         seconds))
        else:
            self.ik_answers.put(self._answer(request, response, seconds))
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

    def _check_timeout(self) -> None:
        if self._in_flight is None:
            return
        request, started, future = self._in_flight
        if time.monotonic() - started < IK_TIMEOUT_S:
            return
        self._in_flight = None
        self.ik_client.remove_pending_request(future)
        self.ik_answers.put(IKAnswer(request, False, 'TIMEOUT',
                                     f'no answer from {SOLVE_IK_SERVICE} within '
                                     f'{IK_TIMEOUT_S:g} s', None, IK_TIMEOUT_S))
        following = self._ik_gate.done()
        if following is not None:
            self._send(following)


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
