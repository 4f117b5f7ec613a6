"""
One ``move_to`` goal from its request to its result, driven by joint-state samples (no ROS).

The logic a motion node wraps, as plain data in and out (the pattern of
:mod:`arm_kinematics.identification.runner`): :class:`MoveGoal` is the action's goal and its
validation, :class:`MoveExecution` plans it from the measured joints, gives the points to send,
and answers each joint-state sample with feedback until the result:

* **Reached** when, after the planned motion's end, the measured tool point (FK of the
  measured joints) is within ``REACHED_TOLERANCE_M`` of the target and every joint is slower
  than ``REST_SPEED_RAD_S``; NOT_REACHED when that has not happened ``SETTLE_TIMEOUT_S`` after
  the end.
* **Cancel**: the motion is stopped along its path from the state it should be in now
  (:meth:`~arm_kinematics.motion.planner.MotionPlanner.stop`); the result, CANCELED, comes
  when the arm is at rest.

A goal is validated before planning: NaN or infinite values, a scaling outside (0, 1] (0 means
1, as in MoveIt) and an unknown motion kind are refused with INVALID_GOAL and the reason. Times
are seconds on the clock of the joint states; joint vectors (5,) [rad] in the arm's order.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple, Optional, Sequence, Union

from arm_kinematics.core.kinematics import fk_position, TOOL_DOWN_PITCH
from arm_kinematics.motion.planner import MotionPlan, MotionPlanner
from arm_kinematics.motion.status import MotionStatus
from arm_kinematics.motion.trajectory import POINT_STEP_S, Trajectory, trajectory_points
import numpy as np

# The measured tool point this close to the target counts as reached [m] ...
REACHED_TOLERANCE_M = 1e-3
# ... once every joint is slower than this [rad/s].
REST_SPEED_RAD_S = 1e-3
# After the planned end, the arm has this long to settle before the goal fails [s].
SETTLE_TIMEOUT_S = 2.0


class MotionKind(enum.IntEnum):
    """The goal's ``motion`` constants."""

    PTP = 0
    LIN = 1


@dataclasses.dataclass(frozen=True)
class MoveGoal:
    """The goal: tool target (3,) [m] in base_link, pitch and roll [rad], kind, scalings."""

    target: tuple[float, float, float]
    pitch: float = TOOL_DOWN_PITCH
    roll: float = 0.0
    motion: int = MotionKind.PTP
    velocity_scaling: float = 1.0
    acceleration_scaling: float = 1.0

    def problem(self) -> Optional[str]:
        """Return why the goal cannot be planned, or None."""
        values = (*self.target, self.pitch, self.roll)
        if len(self.target) != 3 or not all(math.isfinite(v) for v in values):
            return (f'target {tuple(self.target)}, pitch {self.pitch} and roll {self.roll} must '
                    'be finite')
        if self.motion not in tuple(MotionKind):
            return (f'motion must be PTP ({MotionKind.PTP:d}) or LIN ({MotionKind.LIN:d}), got '
                    f'{self.motion}')
        for name in ('velocity_scaling', 'acceleration_scaling'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                return f'{name} must be in (0, 1] (0 means 1), got {value}'
        return None

    def scalings(self) -> tuple[float, float]:
        """Return the velocity and acceleration scalings, 0 read as 1."""
        return (self.velocity_scaling or 1.0, self.acceleration_scaling or 1.0)


class Feedback(NamedTuple):
    """Progress in [0, 1] of the planned duration, the tool point now [m], tracking error [m]."""

    progress: float
    tool_point: np.ndarray
    tracking_error: float


class Result(NamedTuple):
    """The goal's end: a MotionStatus, why, the position error [m], the time taken [s]."""

    code: MotionStatus
    message: str
    position_error: float = math.nan
    duration: float = 0.0
    fraction: float = 0.0

    @property
    def success(self) -> bool:
        """Return True when the arm reached the target."""
        return self.code == MotionStatus.OK


class MoveExecution:
    """
    A goal being carried out: plan, points to send, then feedback per sample until a result.

    Construct with the measured joints at ``time`` [s]; if ``result`` is set at once, the goal
    was refused (nothing to send). Else send :meth:`points` and feed :meth:`on_joint_state`.
    """

    def __init__(self, planner: MotionPlanner, goal: MoveGoal, q_now: Sequence[float],
                 time: float) -> None:
        self.planner, self.goal = planner, goal
        self.target = np.asarray(goal.target, dtype=float)
        self.started = float(time)
        self.result: Optional[Result] = None
        self.trajectory: Optional[Trajectory] = None
        self.canceled = False
        problem = goal.problem()
        if problem is not None:
            self.result = Result(MotionStatus.INVALID_GOAL, problem)
            return
        velocity, acceleration = goal.scalings()
        q_now = np.asarray(q_now, dtype=float)
        if goal.motion == MotionKind.LIN:
            plan = planner.lin(q_now, self.target, goal.pitch, goal.roll, velocity, acceleration)
        else:
            plan = planner.ptp_to(q_now, self.target, goal.pitch, goal.roll, velocity,
                                  acceleration)
        self.plan: MotionPlan = plan
        if not plan.ok:
            self.result = Result(plan.status, plan.message, fraction=plan.fraction)
            return
        self.trajectory = plan.trajectory

    def points(self, step: float = POINT_STEP_S) -> tuple[np.ndarray, ...]:
        """Return the trajectory to send: times from now [s], q, qd, qdd (N, 5)."""
        return trajectory_points(self.trajectory, step)

    def cancel(self, time: float) -> tuple[np.ndarray, ...]:
        """
        Stop along the path from where the motion should be at ``time`` [s].

        Returns the stop's points to send (times from ``time``); the result, CANCELED, comes
        from :meth:`on_joint_state` once the arm is at rest.
        """
        stop = self.planner.stop(self.plan, float(time) - self.started)
        self.trajectory, self.started, self.canceled = stop.trajectory, float(time), True
        return self.points()

    def on_joint_state(self, time: float, q: Sequence[float],
                       qd: Sequence[float]) -> Union[Feedback, Result]:
        """Return the feedback for a measured sample, or the result when the goal has ended."""
        if self.result is not None:
            return self.result
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        elapsed = float(time) - self.started
        duration = self.trajectory.duration
        tool = fk_position(q, self.planner.arm)
        planned = fk_position(self.trajectory.positions(np.array([elapsed]))[0],
                              self.planner.arm)
        at_rest = bool(np.abs(qd).max() < REST_SPEED_RAD_S)
        if elapsed >= duration:
            if self.canceled and at_rest:
                self.result = Result(MotionStatus.CANCELED, 'canceled: stopped along the path',
                                     float(np.linalg.norm(tool - self.target)), elapsed)
                return self.result
            error = float(np.linalg.norm(tool - self.target))
            if not self.canceled and at_rest and error <= REACHED_TOLERANCE_M:
                self.result = Result(MotionStatus.OK, '', error, elapsed, 1.0)
                return self.result
            if elapsed > duration + SETTLE_TIMEOUT_S:
                self.result = Result(
                    MotionStatus.NOT_REACHED,
                    f'the arm did not settle within {REACHED_TOLERANCE_M * 1e3:g} mm of the '
                    f'target {SETTLE_TIMEOUT_S:g} s after the motion: {error * 1e3:.2f} mm away, '
                    f'fastest joint {np.abs(qd).max():.3g} rad/s', error, elapsed)
                return self.result
        progress = 1.0 if duration <= 0.0 else min(max(elapsed / duration, 0.0), 1.0)
        return Feedback(progress, tool, float(np.linalg.norm(tool - planned)))
