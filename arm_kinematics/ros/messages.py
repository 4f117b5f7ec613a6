"""
Messages built from the core's numbers: poses, diagnostics, trajectories, stamps.

Shared by the nodes and the CLI, so that no node module imports another.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence, TYPE_CHECKING

from arm_kinematics.core.monitor import OK, StreamReport
from arm_kinematics.core.names import BASE_FRAME, NS_PER_S
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

if TYPE_CHECKING:   # for the annotation only: fk_node and ik_node load no identification
    from arm_kinematics.identification.experiments import TrajectoryPlan


def pose_stamped(position: Sequence[float], quaternion: Sequence[float], stamp: Any,
                 frame_id: str = BASE_FRAME) -> PoseStamped:
    """Build a PoseStamped from a position [m] and a quaternion (x, y, z, w)."""
    message = PoseStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    point, orientation = message.pose.position, message.pose.orientation
    point.x, point.y, point.z = (float(v) for v in position)
    orientation.x, orientation.y, orientation.z, orientation.w = (float(v) for v in quaternion)
    return message


def diagnostic_array(name: str, report: StreamReport, stamp: Any,
                     hardware_id: str = 'arm') -> DiagnosticArray:
    """Build a DiagnosticArray holding one status from a stream report."""
    level = DiagnosticStatus.OK if report.level == OK else DiagnosticStatus.WARN
    status = DiagnosticStatus(
        level=level, name=name, message=report.message, hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in report.values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array


def error_code_name(response_type: Any, code: int) -> str:
    """Return the name of a response's error-code constant, as the .srv defines it."""
    for name in dir(response_type):
        if name.isupper() and getattr(response_type, name) == code:
            return name
    return f'UNKNOWN_{code}'


def set_message_fields(message: Any, values: Mapping[str, Any]) -> Any:
    """
    Fill a ROS message from a nested mapping, as ``ros2 topic pub`` reads YAML.

    Raises ValueError naming an unknown field. Returns the message.
    """
    fields = message.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise ValueError(f'{type(message).__name__} has no field {name!r}')
        if isinstance(value, Mapping):
            set_message_fields(getattr(message, name), value)
        else:
            setattr(message, name, value)
    return message


def _sec_nanosec(seconds: float) -> dict:
    """Return ``seconds`` [s] (negative: 0) as ROS's sec and nanosec, to the nanosecond."""
    ns = max(0, int(round(seconds * NS_PER_S)))
    return {'sec': ns // NS_PER_S, 'nanosec': ns % NS_PER_S}


def time_message(seconds: float) -> Time:
    """Return a builtin_interfaces/Time for ``seconds`` [s] (negative: 0)."""
    return Time(**_sec_nanosec(seconds))


def duration_message(seconds: float) -> Duration:
    """Return a builtin_interfaces/Duration for ``seconds`` [s] >= 0, to the nanosecond."""
    return Duration(**_sec_nanosec(seconds))


def trajectory_message(plan: TrajectoryPlan, joint_names: Sequence[str]) -> JointTrajectory:
    """Build the JointTrajectory of a plan, stamped at its start (the stream's time base)."""
    message = JointTrajectory(joint_names=list(joint_names))
    message.header.stamp = time_message(plan.start)
    for t, positions, velocities in zip(plan.times, plan.positions, plan.velocities):
        message.points.append(JointTrajectoryPoint(
            positions=positions.tolist(), velocities=velocities.tolist(),
            time_from_start=duration_message(t)))
    return message


def planned_trajectory(joint_names: Sequence[str], start: float, times: Sequence[float],
                       positions: Any, velocities: Any, accelerations: Any) -> JointTrajectory:
    """
    Build a JointTrajectory of planned points, stamped at ``start`` [s] (the stream's time).

    times (N,) [s] from ``start``; positions, velocities, accelerations (N, J) [rad, rad/s,
    rad/s^2], as a joint_trajectory_controller takes them.
    """
    message = JointTrajectory(joint_names=list(joint_names))
    message.header.stamp = time_message(start)
    for t, q, qd, qdd in zip(times, positions, velocities, accelerations):
        message.points.append(JointTrajectoryPoint(
            positions=[float(v) for v in q], velocities=[float(v) for v in qd],
            accelerations=[float(v) for v in qdd], time_from_start=duration_message(t)))
    return message
