"""
ik_node: closed-form IK as services, collision-free, and click-to-move for RViz's Publish Point.

Serves ``solve_ik`` (SolveIK: a Point target, pitch, roll, optional seed) and ``solve_ik_pose``
(SolvePoseIK: a PoseStamped target; the orientation is projected onto what the arm reaches).
Both answer collision-free solutions only (:mod:`arm_kinematics.motion.collision`, the model of
the ``collision.*`` and ``environment.*`` parameters, boxes included): a branch that collides
with the arm itself, the ground or a box is passed over for a free one, and when every branch
collides the answer is COLLISION, the message naming the pair of bodies. Bad requests are
answered with success=false, an error code and the reason; nothing a client sends stops the
node.

Subscribes ``clicked_point`` (geometry_msgs/PointStamped) and solves each click the same way,
seeded by the latest ``joint_states``. When ``command_on_click`` is true it sends the click as a
PTP ``move_to`` goal (arm_kinematics_interfaces/action/MoveTo, at ``click_pitch`` and
``click_roll``) to motion_node, which plans the motion within the joint limits and free of
collisions and moves the arm. Nothing else moves it: with no motion_node (no ``move_to`` server),
the click is refused with a warning naming it and the arm stays where it is; there is no
position-step fallback. motion_node takes one goal at a time: a click while the arm is moving
is rejected (warned) and the arm finishes its motion. A refused or failed motion is warned with
motion_node's reason.
"""

from __future__ import annotations

import math
import sys
from typing import Optional

from arm_kinematics.core import kinematics
from arm_kinematics.core.joint_state import JointStateError, NonFiniteJointError, select_positions
from arm_kinematics.core.names import (
    BASE_FRAME, CLICKED_POINT_TOPIC, IK_NODE, JOINT_STATES_TOPIC, MOTION_NODE,
    MOVE_TO_ACTION, SOLVE_IK_POSE_SERVICE, SOLVE_IK_SERVICE)
from arm_kinematics.motion.collision import (
    CollisionModel, FreeIKResult, ik_collision_free, ik_pose_collision_free)
from arm_kinematics.ros.collision_parameters import declare_collision_parameters
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, overridable,
    run_node, WARN_THROTTLE_S)
from arm_kinematics.ros.messages import error_code_name, pose_stamped
from arm_kinematics_interfaces.action import MoveTo
from arm_kinematics_interfaces.srv import SolveIK, SolvePoseIK
from geometry_msgs.msg import Point, PointStamped
import numpy as np
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

# One turn [rad]: the click pitch and roll are limited to a turn either way.
TURN = 2.0 * math.pi


class SeedError(ValueError):
    """The request's seed cannot be used; ``code`` is the SolveIK error code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


class IKNode(Node):
    """IK services (collision-free) and click-to-move through motion_node."""

    NODE_NAME = IK_NODE
    # Spun by rclpy's EventsExecutor (ros.common.make_executor): no guard conditions here;
    # the move_to action client, a waitable, works on it (test_ik_node's click tests).
    EVENTS_EXECUTOR = True

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.collision = CollisionModel(self.arm, declare_collision_parameters(self, self.arm))
        self.base_frame = declare_parameter(
            self, 'base_frame', BASE_FRAME, 'frame of targets and answers', read_only=True)
        declare_parameter(self, 'command_on_click', False,
                          f'send each clicked point to {MOTION_NODE} as a PTP '
                          f'{MOVE_TO_ACTION} goal')
        # Finite ranges: rclpy refuses NaN, inf and anything beyond a whole turn each way, at
        # start-up (-p click_pitch:=.nan) as at run time.
        declare_parameter(self, 'click_pitch', kinematics.TOOL_DOWN_PITCH,
                          'approach pitch for clicked points [rad] (pi/2: tool down)',
                          limits=(-TURN, TURN))
        declare_parameter(self, 'click_roll', 0.0, 'wrist roll for clicked points [rad]',
                          limits=(-TURN, TURN))
        self.joint_names = list(self.arm.joint_names)   # shared by every answer, never changed
        self.latest_joints: Optional[np.ndarray] = None
        self.move_client = ActionClient(self, MoveTo, MOVE_TO_ACTION)
        self.create_service(SolveIK, SOLVE_IK_SERVICE, self.on_solve_ik)
        self.create_service(SolvePoseIK, SOLVE_IK_POSE_SERVICE, self.on_solve_pose)
        self.create_subscription(PointStamped, CLICKED_POINT_TOPIC, self.on_clicked_point,
                                 COMMAND_QOS)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state,
                                 **overridable(JOINT_STATE_QOS))

    # --- services ------------------------------------------------------------------------------

    def on_solve_ik(self, request: SolveIK.Request,
                    response: SolveIK.Response) -> SolveIK.Response:
        """Solve a position target; every failure is an error code and a reason."""
        return self.guarded(SOLVE_IK_SERVICE, self.solve_position, request, response)

    def on_solve_pose(self, request: SolvePoseIK.Request,
                      response: SolvePoseIK.Response) -> SolvePoseIK.Response:
        """Solve a pose target: position exactly, orientation as near as the arm allows."""
        return self.guarded(SOLVE_IK_POSE_SERVICE, self.solve_pose, request, response)

    def guarded(self, service: str, solve, request, response):
        """Run ``solve(request, response)``: a bad seed or a bug becomes an answer, not a crash."""
        try:
            solve(request, response)
        except SeedError as error:
            self.fail(response, error.code, f'seed: {error}')
        except Exception as error:   # noqa: B902 - a bug must not stop the node
            self.get_logger().error(f'{service} failed: {error!r}')
            self.fail(response, response.INTERNAL_ERROR, f'internal error: {error!r}')
        return response

    def solve_position(self, request: SolveIK.Request, response: SolveIK.Response) -> None:
        """Fill the answer to a SolveIK request."""
        seed = self.parse_seed(request.seed)
        target = (request.target.x, request.target.y, request.target.z)
        # Without all_solutions, the first free branch is the answer: stop checking there.
        result = ik_collision_free(target, self.collision, pitch=request.pitch,
                                   roll=request.roll, seed=seed,
                                   all_branches=request.all_solutions)
        self.fill_answer(response, result, request.all_solutions)

    def solve_pose(self, request: SolvePoseIK.Request, response: SolvePoseIK.Response) -> None:
        """Fill the answer to a SolvePoseIK request."""
        seed = self.parse_seed(request.seed)
        frame = request.target.header.frame_id
        if frame not in ('', self.base_frame):
            self.fail(response, SolvePoseIK.Response.INVALID_TARGET,
                      f'target frame {frame!r} is not {self.base_frame!r} (or empty)')
            return
        position = request.target.pose.position
        target = (position.x, position.y, position.z)
        o = request.target.pose.orientation
        quaternion = (o.x, o.y, o.z, o.w)
        if not all(map(math.isfinite, quaternion)):
            self.fail(response, SolvePoseIK.Response.NOT_FINITE,
                      f'orientation {list(quaternion)} is not finite')
            return
        try:
            result = ik_pose_collision_free(target, quaternion, self.collision, seed=seed)
        except ValueError as error:    # a zero quaternion
            self.fail(response, SolvePoseIK.Response.INVALID_TARGET, str(error))
            return
        self.fill_answer(response, result.ik)
        if result.ik.ok:
            response.reached = pose_stamped(result.reached_position, result.reached_quaternion,
                                            self.get_clock().now().to_msg(), self.base_frame)
            response.orientation_error = result.orientation_error

    def parse_seed(self, seed: JointState) -> Optional[np.ndarray]:
        """Return the seed's positions in joint order, None for an empty seed; SeedError if bad."""
        if not seed.name and not seed.position:
            return None
        try:
            return select_positions(seed.name, seed.position, self.arm.joint_names)
        except NonFiniteJointError as error:
            raise SeedError(SolveIK.Response.NOT_FINITE, str(error)) from None
        except JointStateError as error:
            raise SeedError(SolveIK.Response.INVALID_SEED, str(error)) from None

    def fill_answer(self, response, result: FreeIKResult,
                    all_solutions: bool = False) -> None:
        """Copy a collision-free IK answer into a SolveIK or SolvePoseIK response."""
        response.success = result.ok
        response.error_code = int(result.status)
        response.message = result.message
        if not result.ok:
            return
        response.joint_names = self.joint_names
        response.positions = result.best.tolist()
        if all_solutions:
            stamp = self.get_clock().now().to_msg()
            response.alternatives = [self.joint_state(s.q, stamp) for s in result.solutions]

    @staticmethod
    def fail(response, code: int, message: str):
        """Mark a response as failed with an error code and a reason, and no solution."""
        response.success = False
        response.error_code = code
        response.message = message
        response.joint_names, response.positions = [], []   # even if filled before a bug
        return response

    def joint_state(self, q: np.ndarray, stamp) -> JointState:
        """Return a JointState of the arm's joint names and positions q [rad] at ``stamp``."""
        message = JointState()
        message.header.stamp = stamp
        message.name = self.joint_names
        message.position = q.tolist()
        return message

    # --- click to move -------------------------------------------------------------------------

    def on_joint_state(self, message: JointState) -> None:
        """Remember the arm's latest configuration as the seed for clicks."""
        try:
            self.latest_joints = select_positions(message.name, message.position,
                                                  self.arm.joint_names)
        except JointStateError:
            pass   # fk_node reports bad joint states; a click then goes unseeded

    def on_clicked_point(self, message: PointStamped) -> None:
        """Solve a clicked point and, if command_on_click, send it to motion_node (PTP)."""
        frame = message.header.frame_id
        if frame not in ('', self.base_frame):
            self.get_logger().warning(
                f'{CLICKED_POINT_TOPIC} in frame {frame!r} refused: only {self.base_frame!r} '
                '(or empty)',
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        point = message.point
        pitch = self.get_parameter('click_pitch').value
        roll = self.get_parameter('click_roll').value
        result = ik_collision_free((point.x, point.y, point.z), self.collision, pitch=pitch,
                                   roll=roll, seed=self.latest_joints, all_branches=False)
        if not result.ok:
            self.get_logger().warning(f'clicked point: {result.status.name}: {result.message}',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        if not self.get_parameter('command_on_click').value:
            self.get_logger().debug(f'clicked point solved ({result.solutions[0].branch.name}); '
                                    'command_on_click is false, so the arm stays')
            return
        self.move_to(MoveTo.Goal(target=Point(x=point.x, y=point.y, z=point.z), pitch=pitch,
                                 roll=roll, motion=MoveTo.Goal.PTP))

    def move_to(self, goal: MoveTo.Goal) -> None:
        """Send a move_to goal to motion_node; without it, warn and leave the arm where it is."""
        if not self.move_client.server_is_ready():
            self.get_logger().warning(
                f'clicked point not sent: {self.resolve_topic_name(MOVE_TO_ACTION)} is not '
                f'available (is {MOTION_NODE} running?); the arm stays where it is',
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        target = goal.target
        where = f'({target.x:.4g}, {target.y:.4g}, {target.z:.4g})'
        self.move_client.send_goal_async(goal).add_done_callback(
            lambda future: self.on_goal_answer(future, where))

    def on_goal_answer(self, future: Future, where: str) -> None:
        """Warn when motion_node rejects a click's goal; else wait for its result."""
        handle = future.result()
        if not handle.accepted:
            self.get_logger().warning(
                f'clicked point {where}: {MOTION_NODE} rejected the {MOVE_TO_ACTION} goal, it '
                'takes one at a time: click again once the arm has stopped')
            return
        self.get_logger().info(f'clicked point {where}: {MOTION_NODE} is moving the arm (PTP)')
        handle.get_result_async().add_done_callback(
            lambda result: self.on_move_result(result, where))

    def on_move_result(self, future: Future, where: str) -> None:
        """Warn with motion_node's reason when a click's motion did not get there."""
        result = future.result().result
        if result.success:
            self.get_logger().info(f'clicked point {where}: reached, '
                                   f'{result.position_error * 1e3:.2f} mm off')
            return
        code = error_code_name(MoveTo.Result, result.error_code)
        self.get_logger().warning(f'clicked point {where}: {MOVE_TO_ACTION} failed: {code}: '
                                  f'{result.message}')

    def destroy_node(self) -> None:
        """Destroy the action client (destroying the node leaves it), then the node."""
        self.move_client.destroy()
        super().destroy_node()


def main(args=None) -> int:
    """Entry point of ``ik_node``."""
    return run_node(IKNode, args)


if __name__ == '__main__':
    sys.exit(main())
