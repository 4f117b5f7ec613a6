"""
motion_node: the ``move_to`` action, planned motions within every limit, collision-free.

Serves ``move_to`` (arm_kinematics_interfaces/action/MoveTo): a PTP or LIN motion of the tool to
a target, planned by :class:`~arm_kinematics.motion.planner.MotionPlanner` from the measured
joints and carried out by :class:`~arm_kinematics.motion.execution.MoveExecution`. The plan goes
to ``joint_trajectory_controller/joint_trajectory`` (trajectory_msgs/JointTrajectory: positions,
velocities and accelerations every 10 ms), stamped LEAD_TIME_S of wall time after the latest
``joint_states`` sample, in stream time at the stream's pace (sim time at x10: ten times as
long; :class:`~arm_kinematics.core.monitor.StreamPace`), so that the controller starts it on
time from rest; feedback (progress,
the measured tool point, the tracking error) and the result come from ``joint_states``.

* **Reached** (success) means the measured tool point within 1 mm of the target, at rest.
* **Cancel** stops the arm along its path within its limits (result CANCELED); so does the
  node's shutdown (the goal is then aborted).
* **One goal at a time**: a second goal while one is active is rejected. The planner plans
  from rest, so replacing a goal in flight would first need the arm stopped; a client that
  wants another target cancels, waits for the result, then sends it.
* **Bad goals** (NaN, a scaling outside (0, 1], an unknown motion) are accepted and aborted with
  INVALID_GOAL and the reason, since a ROS 2 rejection carries no message; refused plans are
  aborted with their code (IK's, COLLISION, PATH_INFEASIBLE with the feasible fraction). No
  ``joint_states`` for ``sample_timeout`` s during a goal aborts it (NOT_REACHED). The node
  keeps serving.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Optional

from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.monitor import StreamPace
from arm_kinematics.core.names import (
    JOINT_STATES_TOPIC, MOTION_NODE, MOVE_TO_ACTION, stamp_seconds, TRAJECTORY_TOPIC)
from arm_kinematics.motion.execution import Feedback, MotionKind, MoveExecution, MoveGoal, Result
from arm_kinematics.motion.lin import import_toppra
from arm_kinematics.motion.planner import MotionPlanner
from arm_kinematics.motion.status import MotionStatus
from arm_kinematics.ros.collision_parameters import declare_collision_parameters
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, overridable,
    run_node, steady_clock, WARN_THROTTLE_S)
from arm_kinematics.ros.messages import planned_trajectory
from arm_kinematics_interfaces.action import MoveTo
from geometry_msgs.msg import Point
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

# A trajectory starts this long (wall time, at the stream's pace) after the latest joint-state
# sample, so that it reaches the controller before its first point is due [s].
LEAD_TIME_S = 0.2
# Feedback at most this often (stream time) [s].
FEEDBACK_PERIOD_S = 0.05
# The watchdog looks this often (steady time) [s].
WATCHDOG_PERIOD_S = 0.5
# The hour, the longest sample_timeout [s].
HOUR_S = 3600.0
SHUTDOWN_REASON = 'the node is shutting down: the arm stopped along its path'


class MotionNode(Node):
    """The move_to action server."""

    NODE_NAME = MOTION_NODE

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        collision = declare_collision_parameters(self, self.arm)
        self.sample_timeout = declare_parameter(
            self, 'sample_timeout', 2.0, f'a goal without {JOINT_STATES_TOPIC} this long is '
            'aborted [s] (wall time)', read_only=True, limits=(0.0, HOUR_S))
        self.planner = MotionPlanner(self.arm, collision=collision)
        self.names = list(self.arm.joint_names)
        self.busy = False                  # a goal is accepted, until it has ended
        self.goal: Optional[ServerGoalHandle] = None
        self.execution: Optional[MoveExecution] = None
        self.sample_wanted: Optional[Future] = None   # the next sample, for a goal's start
        self.ended: Optional[Future] = None           # the execution's result
        self.latest: Optional[tuple[float, object, object]] = None   # (t [s], q, qd)
        self.last_sample = -math.inf      # monotonic time of the latest sample [s]
        self.pace = StreamPace()          # of joint_states: when a trajectory starts
        self.waiting_since = math.inf     # monotonic time a goal started waiting [s]
        self.last_feedback = -math.inf    # stream time of the latest feedback [s]
        self.stop_reason: Optional[str] = None
        self.trajectory_publisher = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC,
                                                          COMMAND_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state,
                                 **overridable(JOINT_STATE_QOS))
        self.action_server = ActionServer(
            self, MoveTo, MOVE_TO_ACTION, self.on_execute,
            callback_group=ReentrantCallbackGroup(),
            goal_callback=self.on_goal, cancel_callback=self.on_cancel)
        self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog, clock=steady_clock())

    # --- joint states ---------------------------------------------------------------------------

    def on_joint_state(self, message: JointState) -> None:
        """Keep the latest sample; start a waiting goal; answer the running one."""
        try:
            q = select_positions(message.name, message.position, self.names)
            qd = select_positions(message.name, message.velocity, self.names, 'velocity')
        except JointStateError as error:
            self.get_logger().warning(f'{JOINT_STATES_TOPIC} ignored: {error}',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        t = stamp_seconds(message.header.stamp)
        self.latest, self.last_sample = (t, q, qd), time.monotonic()
        self.pace.arrived(t, self.last_sample)
        # A goal starts from a sample once the stream's pace is known (a second of it), so
        # that its trajectory's lead holds in sim time too.
        if (self.sample_wanted is not None and not self.sample_wanted.done()
                and self.pace.measured):
            self.sample_wanted.set_result(self.latest)
        if self.execution is None or self.ended.done():
            return
        answer = self.execution.on_joint_state(t, q, qd)
        if isinstance(answer, Result):
            self.ended.set_result(answer)
        elif t - self.last_feedback >= FEEDBACK_PERIOD_S:
            self.last_feedback = t
            self.send_feedback(answer)

    def send_feedback(self, feedback: Feedback) -> None:
        """Publish a goal's feedback."""
        x, y, z = (float(v) for v in feedback.tool_point)
        self.goal.publish_feedback(MoveTo.Feedback(
            progress=feedback.progress, tool_point=Point(x=x, y=y, z=z),
            tracking_error=feedback.tracking_error))

    # --- the action -----------------------------------------------------------------------------

    def on_goal(self, _goal: MoveTo.Goal) -> GoalResponse:
        """Accept a goal unless one is active (see the module docstring)."""
        if self.busy or self.stop_reason is not None:
            self.get_logger().warning(f'{MOVE_TO_ACTION}: goal rejected, a goal is active')
            return GoalResponse.REJECT
        self.busy = True
        return GoalResponse.ACCEPT

    def on_cancel(self, _goal: ServerGoalHandle) -> CancelResponse:
        """Accept: the arm stops along its path, the result (CANCELED) comes at rest."""
        self.stop()
        return CancelResponse.ACCEPT

    async def on_execute(self, goal: ServerGoalHandle) -> MoveTo.Result:
        """Plan from the next sample, send the trajectory, end the goal as the motion ended."""
        try:
            result = await self.execute(goal)
        except Exception as error:   # noqa: B902 - a bug must not stop the node
            self.get_logger().error(f'{MOVE_TO_ACTION} failed: {error!r}')
            result, code = Result(None, f'internal error: {error!r}'), MoveTo.Result.INTERNAL_ERROR
        else:
            code = int(result.code)
        self.execution = self.ended = self.sample_wanted = None
        self.goal, self.busy = None, False
        answer = MoveTo.Result(
            success=result.success, error_code=code, message=result.message,
            feasible_fraction=float(result.fraction), position_error=float(result.position_error),
            duration=float(result.duration))
        if result.success:
            goal.succeed()
        elif goal.is_cancel_requested and result.code == MotionStatus.CANCELED:
            goal.canceled()
        else:
            goal.abort()
        if not result.success:
            self.get_logger().info(f'{MOVE_TO_ACTION}: error {code}: {result.message}')
        return answer

    async def execute(self, goal: ServerGoalHandle) -> Result:
        """Return the result of one goal (the body of on_execute)."""
        self.goal = goal
        request = goal.request
        move = MoveGoal((request.target.x, request.target.y, request.target.z), request.pitch,
                        request.roll, request.motion, request.velocity_scaling,
                        request.acceleration_scaling)
        problem = move.problem()
        if problem is not None:           # refused before waiting for the arm
            return Result(MotionStatus.INVALID_GOAL, problem)
        if move.motion == MotionKind.LIN:
            import_toppra()               # the first LIN's import, before its start sample
        self.sample_wanted = Future(executor=self.executor)
        self.waiting_since = time.monotonic()
        sample = await self.sample_wanted
        if self.stop_reason is not None or goal.is_cancel_requested:
            return Result(MotionStatus.CANCELED, self.stop_reason or 'canceled before it began')
        if sample is None:
            return Result(MotionStatus.NOT_REACHED, self.no_samples())
        t, q, _ = sample
        start = t + self.pace.lead(LEAD_TIME_S)
        execution = MoveExecution(self.planner, move, q, start)
        if execution.result is not None:
            return execution.result
        self.ended = Future(executor=self.executor)
        self.execution, self.last_feedback = execution, -math.inf
        self.publish(start, execution.points())
        result = await self.ended
        if result.code == MotionStatus.CANCELED and self.stop_reason is not None:
            result = result._replace(message=self.stop_reason)
        return result

    def publish(self, start: float, points: tuple) -> None:
        """Send trajectory points (times from ``start`` [s], q, qd, qdd) to the controller."""
        self.trajectory_publisher.publish(planned_trajectory(self.names, start, *points))

    def stop(self, reason: Optional[str] = None) -> None:
        """
        Stop the motion in progress along its path, LEAD_TIME_S (wall) after the latest sample.

        ``reason``: why, when it is not the client's cancel (the goal is then aborted with it,
        and no new goal is accepted).
        """
        if reason is not None:
            self.stop_reason = reason
        execution = self.execution
        if execution is None or execution.canceled or self.ended is None or self.ended.done():
            return           # nothing moving: a goal still waiting sees the request itself
        start = self.latest[0] + self.pace.lead(LEAD_TIME_S)
        self.publish(start, execution.cancel(start))

    def on_watchdog(self) -> None:
        """Abort a goal whose joint states are overdue (sample_timeout, wall time)."""
        overdue = time.monotonic() - max(self.last_sample, self.waiting_since)
        if overdue <= self.sample_timeout:
            return
        if self.sample_wanted is not None and not self.sample_wanted.done():
            self.sample_wanted.set_result(None)
        elif self.ended is not None and not self.ended.done():
            self.ended.set_result(Result(MotionStatus.NOT_REACHED, self.no_samples()))

    def no_samples(self) -> str:
        """Say that the joint states stopped."""
        return (f'no {JOINT_STATES_TOPIC} for {self.sample_timeout:g} s: is the arm running? '
                'The arm was told nothing more.')

    # --- shutdown -------------------------------------------------------------------------------

    def finish_work(self) -> Callable[[], bool]:
        """
        Stop a motion along its path; returns whether its goal has ended.

        :func:`~arm_kinematics.ros.common.run_node` calls it on a stop signal and spins until
        then, so that the goal is aborted with its result sent.
        """
        self.stop(SHUTDOWN_REASON)
        if self.sample_wanted is not None and not self.sample_wanted.done():
            self.sample_wanted.set_result(None)
        return lambda: not self.busy

    def destroy_node(self) -> None:
        """Stop a motion (along its path), then the action server and the node."""
        self.stop(SHUTDOWN_REASON)
        self.action_server.destroy()
        super().destroy_node()


def main(args=None) -> int:
    """Entry point of ``motion_node``."""
    return run_node(MotionNode, args)


if __name__ == '__main__':
    sys.exit(main())
