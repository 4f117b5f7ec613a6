"""
fk_node: publishes the tool pose for every joint state, and serves FK on request.

Subscribes ``joint_states`` (sensor_msgs/JointState, sensor-data QoS; joints matched by name).
Publishes ``ee_pose`` (geometry_msgs/PoseStamped in ``base_frame``, stamped as the joint state).
Serves ``compute_fk`` (arm_kinematics_interfaces/ComputeFK). A joint state missing a joint,
with mismatched lengths or a non-finite value gives no pose and a throttled warning.
Publishes ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics_period`` s:
WARN, naming the input, when no good joint state came for ``stale_timeout`` s (no pose is
published for input that is not there); OK again as soon as joint states return.
Publishes ``robot_description`` (std_msgs/String, the URDF of the configured arm) once at start,
reliable and transient local with depth 1, as robot_state_publisher offers it: RViz's
RobotModel display and late subscribers get it whenever they join.
"""

from __future__ import annotations

import sys
import time

from arm_kinematics.core import kinematics
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.monitor import StreamMonitor, WARN
from arm_kinematics.core.names import (
    BASE_FRAME, COMPUTE_FK_SERVICE, DIAGNOSTICS_TOPIC, EE_POSE_TOPIC, FK_NODE,
    JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC)
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.ros.common import (
    declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, LATCHED_QOS, overridable,
    POSE_QOS, run_node, steady_clock, WARN_THROTTLE_S)
from arm_kinematics.ros.messages import diagnostic_array, pose_stamped
from arm_kinematics_interfaces.srv import ComputeFK
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

# The URDF, latched: reliable, transient local, the last one kept (robot_state_publisher's QoS).
DESCRIPTION_QOS = LATCHED_QOS


class FKNode(Node):
    """Joint states in, tool poses out."""

    NODE_NAME = FK_NODE
    # Spun by rclpy's EventsExecutor (ros.common.make_executor): no guard conditions here.
    EVENTS_EXECUTOR = True

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.base_frame = declare_parameter(
            self, 'base_frame', BASE_FRAME, 'frame_id of the published poses', read_only=True)
        # QoS overridable at start-up, e.g. -p qos_overrides./joint_states.subscription.
        # reliability:=reliable for a lossless path from a reliable publisher.
        self.pose_publisher = self.create_publisher(PoseStamped, EE_POSE_TOPIC,
                                                    **overridable(POSE_QOS))
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state,
                                 **overridable(JOINT_STATE_QOS))
        self.create_service(ComputeFK, COMPUTE_FK_SERVICE, self.on_compute_fk)
        stale_timeout = declare_parameter(
            self, 'stale_timeout', 0.5,
            f'seconds without a good joint state before {DIAGNOSTICS_TOPIC} warns', read_only=True,
            limits=(1e-3, 3600.0))
        period = declare_parameter(self, 'diagnostics_period', 1.0,
                                   f'seconds between {DIAGNOSTICS_TOPIC} reports', read_only=True,
                                   limits=(1e-3, 3600.0))
        self.input_monitor = StreamMonitor(JOINT_STATES_TOPIC, stale_timeout)
        self.diagnostics_publisher = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        # A steady clock: reports go on when sim time stops or jumps backwards.
        self.create_timer(period, self.publish_diagnostics, clock=steady_clock())
        self.was_stale = False
        self.description_publisher = self.create_publisher(
            String, ROBOT_DESCRIPTION_TOPIC, DESCRIPTION_QOS)
        self.description_publisher.publish(String(data=arm_urdf(self.arm)))

    def on_joint_state(self, message: JointState) -> None:
        """Publish the pose of one joint state, or warn (throttled) why not."""
        try:
            q = select_positions(message.name, message.position, self.arm.joint_names)
        except JointStateError as error:
            self.input_monitor.refused(str(error))
            self.get_logger().warning(f'{JOINT_STATES_TOPIC}: {error}; no pose published',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        self.input_monitor.good(time.monotonic())
        try:
            position, quaternion = kinematics.fk_position_quaternion(q, self.arm)
        except Exception as error:   # noqa: B902 - a bug must not stop the node
            self.get_logger().error(f'{JOINT_STATES_TOPIC}: FK failed: {error!r}',
                                    throttle_duration_sec=WARN_THROTTLE_S)
            return
        self.pose_publisher.publish(
            pose_stamped(position, quaternion, message.header.stamp, self.base_frame))

    def publish_diagnostics(self) -> None:
        """Report the joint_states input on /diagnostics; log when it goes stale or returns."""
        report = self.input_monitor.report(time.monotonic())
        stale = report.level == WARN
        if stale and not self.was_stale:
            self.get_logger().warning(report.message)
        elif self.was_stale and not stale:
            self.get_logger().info(report.message)
        self.was_stale = stale
        self.diagnostics_publisher.publish(diagnostic_array(
            f'{self.get_name()}: {JOINT_STATES_TOPIC} input', report,
            self.get_clock().now().to_msg()))

    def on_compute_fk(self, request: ComputeFK.Request,
                      response: ComputeFK.Response) -> ComputeFK.Response:
        """Answer the pose for the requested joint positions, or success=false and why."""
        try:
            q = select_positions(request.joint_names, request.positions, self.arm.joint_names)
            position, quaternion = kinematics.fk_position_quaternion(q, self.arm)
        except JointStateError as error:
            response.success = False
            response.message = str(error)
            return response
        except Exception as error:   # noqa: B902 - a bug must not stop the node
            self.get_logger().error(f'{COMPUTE_FK_SERVICE} failed: {error!r}')
            response.success = False
            response.message = f'internal error: {error!r}'
            return response
        response.pose = pose_stamped(position, quaternion, self.get_clock().now().to_msg(),
                                     self.base_frame)
        response.success = True
        return response


def main(args=None) -> int:
    """Entry point of ``fk_node``."""
    return run_node(FKNode, args)


if __name__ == '__main__':
    sys.exit(main())
