"""
ik_node: closed-form IK as services, and click-to-move for RViz's Publish Point tool.

Serves ``solve_ik`` (SolveIK: a Point target, pitch, roll, optional seed) and ``solve_ik_pose``
(SolvePoseIK: a PoseStamped target; the orientation is projected onto what the arm reaches).
Subscribes ``clicked_point`` (geometry_msgs/PointStamped) and, when ``command_on_click`` is true,
publishes the solution on ``forward_position_controller/commands`` (std_msgs/Float64MultiArray,
joint order), seeded by the latest ``joint_states``. Bad requests are answered with
success=false, an error code and the reason; nothing a client sends stops the node.
"""

from __future__ import annotations

import math
import sys
from typing import Optional

from arm_kinematics.core import kinematics
from arm_kinematics.core.joint_state import JointStateError, NonFiniteJointError, select_positions
from arm_kinematics.core.names import (
    BASE_FRAME, CLICKED_POINT_TOPIC, IK_NODE, JOINT_STATES_TOPIC, POSITION_COMMAND_TOPIC,
    SOLVE_IK_POSE_SERVICE, SOLVE_IK_SERVICE)
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, overridable,
    run_node, WARN_THROTTLE_S)
from arm_kinematics.ros.messages import pose_stamped
from arm_kinematics_interfaces.srv import SolveIK, SolvePoseIK
from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

# One turn [rad]: the click pitch and roll are limited to a turn either way.
TURN = 2.0 * math.pi


class SeedError(ValueError):
    """The request's seed cannot be used; ``code`` is the SolveIK error code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


class IKNode(Node):
    """IK services and click-to-move."""

    NODE_NAME = IK_NODE
    # Spun by rclpy's EventsExecutor (ros.common.make_executor): no guard conditions here.
    EVENTS_EXECUTOR = True

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.base_frame = declare_parameter(
            self, 'base_frame', BASE_FRAME, 'frame of targets and answers', read_only=True)
        declare_parameter(self, 'command_on_click', False,
                          'publish the IK solution of each clicked point as a position command')
        # Finite ranges: rclpy refuses NaN, inf and anything beyond a whole turn each way, at
        # start-up (-p click_pitch:=.nan) as at run time.
        declare_parameter(self, 'click_pitch', kinematics.TOOL_DOWN_PITCH,
                          'approach pitch for clicked points [rad] (pi/2: tool down)',
                          limits=(-TURN, TURN))
        declare_parameter(self, 'click_roll', 0.0, 'wrist roll for clicked points [rad]',
                          limits=(-TURN, TURN))
        self.joint_names = list(self.arm.joint_names)   # shared by every answer, never changed
        self.latest_joints: Optional[np.ndarray] = None
        self.command_publisher = self.create_publisher(
            Float64MultiArray, POSITION_COMMAND_TOPIC, COMMAND_QOS)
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
        # Without a seed or all_solutions, the first valid branch is the answer: stop there.
        result = kinematics.ik(target, self.arm, pitch=request.pitch, roll=request.roll,
                               seed=seed, all_branches=request.all_solutions)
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
            result = kinematics.ik_pose(target, quaternion, self.arm, seed=seed)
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

    def fill_answer(self, response, result: kinematics.IKResult,
                    all_solutions: bool = False) -> None:
        """Copy an IKResult into a SolveIK or SolvePoseIK response (alternatives if asked)."""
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
        """Solve a clicked point and, if command_on_click, command the arm there."""
        frame = message.header.frame_id
        if frame not in ('', self.base_frame):
            self.get_logger().warning(
                f'{CLICKED_POINT_TOPIC} in frame {frame!r} refused: only {self.base_frame!r} '
                '(or empty)',
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        point = message.point
        result = kinematics.ik(
            (point.x, point.y, point.z), self.arm,
            pitch=self.get_parameter('click_pitch').value,
            roll=self.get_parameter('click_roll').value, seed=self.latest_joints)
        if not result.ok:
            self.get_logger().warning(f'clicked point: {result.status.name}: {result.message}',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        if not self.get_parameter('command_on_click').value:
            self.get_logger().debug(f'clicked point solved ({result.solutions[0].branch.name}); '
                                    'command_on_click is false, so the arm stays')
            return
        self.command_publisher.publish(Float64MultiArray(data=result.best.tolist()))


def main(args=None) -> int:
    """Entry point of ``ik_node``."""
    return run_node(IKNode, args)


if __name__ == '__main__':
    sys.exit(main())
