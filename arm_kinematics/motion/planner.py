"""
The motion planner: PTP and LIN motions from rest to rest, within every limit, collision-free.

:class:`MotionPlanner` plans (:mod:`~arm_kinematics.motion.ptp` with Ruckig,
:mod:`~arm_kinematics.motion.lin` with TOPP-RA) under the configured limits less a margin
(``LIMIT_MARGIN`` below the kinematic limits, ``EFFORT_MARGIN`` below the effort limits), then
checks the result (:func:`~arm_kinematics.motion.trajectory.check_trajectory`) against the
configured limits themselves and for collisions. A plan that fails its check is planned again
with lower limits, up to ``REPLANS`` times, and refused after that.

Every answer is a :class:`MotionPlan`: a trajectory and OK, or a
:class:`~arm_kinematics.motion.status.MotionStatus` with a message naming why, and for a LIN
the fraction of the line that is feasible. :meth:`MotionPlanner.stop` brings a planned motion
to rest along its path from any instant (:mod:`~arm_kinematics.motion.stop`).

Jerk limits (``joint_limits.jerk``, when set) hold for PTP motions only: TOPP-RA times a LIN,
and a stop decelerates, with path accelerations that step, so neither is planned nor checked
against them.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

from arm_kinematics.core.collision_geometry import CollisionConfig
from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.inertials import ArmInertials, nominal_inertials
from arm_kinematics.core.kinematics import ik, IKStatus, TOOL_DOWN_PITCH
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.motion.collision import CollisionModel, ik_collision_free
from arm_kinematics.motion.lin import line_path, LineRefusal, parameterize, toppra_constraints
from arm_kinematics.motion.ptp import PtpPlanner
from arm_kinematics.motion.status import from_ik, MotionStatus
from arm_kinematics.motion.stop import stop_along
from arm_kinematics.motion.trajectory import (
    check_trajectory, CheckReport, EFFORT_MARGIN, LIMIT_MARGIN, MotionLimits, Trajectory)
import numpy as np

# A plan that fails its check is planned again with lower limits at most this often.
REPLANS = 3
# Each replan lowers the breached limit by the breach's ratio and this much more [1].
REPLAN_EXTRA = 0.01
# TOPP-RA constraint sets kept, one per set of limits (scalings) [1].
CONSTRAINT_CACHE = 16


class MotionPlan(NamedTuple):
    """
    A planned motion, or why there is none.

    ``trajectory``: None unless OK. ``fraction``: of the path that is feasible (1 when OK; for
    a refused LIN, how far along the line the trouble starts). ``limits``: those planned
    under; ``report``: the check of the trajectory (None if none was planned).
    """

    status: MotionStatus
    message: str
    trajectory: Optional[Trajectory] = None
    fraction: float = 0.0
    limits: Optional[MotionLimits] = None
    report: Optional[CheckReport] = None
    q_goal: Optional[np.ndarray] = None

    @property
    def ok(self) -> bool:
        """Return True when the plan holds a checked trajectory."""
        return self.status is MotionStatus.OK


class MotionPlanner:
    """
    Plans for one arm: its limits, its rigid-body model, its collision model (None: none).

    Joint vectors (5,) [rad]; targets (3,) [m] in base_link; pitch and roll [rad] as in
    :func:`~arm_kinematics.core.kinematics.ik`; scalings in (0, 1] as MoveIt's.
    """

    def __init__(self, arm: ArmConfig, inertials: Optional[ArmInertials] = None,
                 collision: Optional[CollisionConfig] = None,
                 check_collisions: bool = True) -> None:
        self.arm = arm
        inertials = inertials or nominal_inertials().replace(joint_names=arm.joint_names)
        self.dynamics = RigidBodyArm(arm, inertials)
        self.collision = CollisionModel(arm, collision) if check_collisions else None
        self._ptp = PtpPlanner()
        self._toppra: dict = {}

    def lin_constraints(self, limits: MotionLimits) -> list | str:
        """Return TOPP-RA's constraints for these limits, built once (see toppra_constraints)."""
        key = b''.join(np.asarray(v, dtype=float).tobytes() for v in (
            limits.velocity, limits.acceleration, limits.effort))
        if key not in self._toppra:
            if len(self._toppra) >= CONSTRAINT_CACHE:
                self._toppra.clear()
            self._toppra[key] = toppra_constraints(limits, self.dynamics)
        return self._toppra[key]

    def limits(self, velocity_scaling: float = 1.0,
               acceleration_scaling: float = 1.0) -> tuple[MotionLimits, MotionLimits]:
        """Return (the limits to plan under, the limits the check holds the plan to)."""
        plan = MotionLimits.of_arm(self.arm, velocity_scaling, acceleration_scaling,
                                   LIMIT_MARGIN, EFFORT_MARGIN)
        return plan, MotionLimits.of_arm(self.arm, velocity_scaling, acceleration_scaling)

    def _endpoint_refusal(self, q: np.ndarray, what: str) -> Optional[MotionPlan]:
        if q.shape != (5,) or not np.all(np.isfinite(q)):
            return MotionPlan(MotionStatus.NOT_FINITE, f'the {what} must be 5 finite joint '
                                                       f'values [rad], got {q.tolist()}')
        outside = (q < np.array(self.arm.lower)) | (q > np.array(self.arm.upper))
        if outside.any():
            joint = int(np.flatnonzero(outside)[0])
            return MotionPlan(MotionStatus.JOINT_LIMITS,
                              f'the {what} puts {self.arm.joint_names[joint]} at '
                              f'{q[joint]:.6g} rad, outside its limits')
        if self.collision is not None:
            contact = self.collision.collides(q)
            if contact is not None:
                return MotionPlan(MotionStatus.COLLISION,
                                  f'the {what} collides: {contact.describe()}')
        return None

    def ptp(self, q_start: Sequence[float], q_goal: Sequence[float],
            velocity_scaling: float = 1.0, acceleration_scaling: float = 1.0) -> MotionPlan:
        """Plan a PTP motion between two joint configurations."""
        start, goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        for q, what in ((start, 'start'), (goal, 'goal')):
            refusal = self._endpoint_refusal(q, what)
            if refusal is not None:
                return refusal
        plan_limits, hard = self.limits(velocity_scaling, acceleration_scaling)
        for _ in range(REPLANS + 1):
            trajectory = self._ptp.plan(start, goal, plan_limits)
            report = check_trajectory(trajectory, hard, self.dynamics, self.collision)
            effort_share = report.ratios['effort'] / (1.0 - EFFORT_MARGIN)
            if report.collision is not None:
                when, contact = report.collision
                return MotionPlan(
                    MotionStatus.PATH_INFEASIBLE,
                    f'the PTP motion collides at t = {when:.3f} s: {contact.describe()}',
                    fraction=when / trajectory.duration if trajectory.duration else 0.0,
                    limits=plan_limits, report=report)
            if report.ok and effort_share <= 1.0:
                return MotionPlan(MotionStatus.OK, '', trajectory, 1.0, plan_limits, report,
                                  goal)
            plan_limits = _lowered(plan_limits, report, effort_share)
        return MotionPlan(MotionStatus.PATH_INFEASIBLE, _breach_message(report, self.arm),
                          limits=plan_limits, report=report)

    def ptp_to(self, q_start: Sequence[float], target: Sequence[float],
               pitch: float = TOOL_DOWN_PITCH, roll: float = 0.0,
               velocity_scaling: float = 1.0, acceleration_scaling: float = 1.0) -> MotionPlan:
        """
        Plan a PTP motion to a tool pose: the free IK branch nearest q_start whose motion is free.

        Refused with the IK's code, COLLISION when every branch collides at the target, or
        PATH_INFEASIBLE when every free branch's motion collides on the way.
        """
        start = np.asarray(q_start, dtype=float)
        refusal = self._endpoint_refusal(start, 'start')
        if refusal is not None:
            return refusal
        if self.collision is not None:
            answer = ik_collision_free(target, self.collision, pitch, roll, seed=start)
        else:
            answer = ik(target, self.arm, pitch, roll, seed=start)
        if not answer.ok:
            return MotionPlan(from_ik(answer.status) if isinstance(answer.status, IKStatus)
                              else answer.status, answer.message)
        plans = []
        for solution in answer.solutions:
            plans.append(self.ptp(start, solution.q, velocity_scaling, acceleration_scaling))
            if plans[-1].ok:
                return plans[-1]
        return MotionPlan(plans[0].status, f'no IK branch can be reached: {plans[0].message}'
                          + ''.join(f'; next branch: {p.message}' for p in plans[1:]),
                          fraction=plans[0].fraction, report=plans[0].report)

    def lin(self, q_start: Sequence[float], target: Sequence[float],
            pitch: float = TOOL_DOWN_PITCH, roll: float = 0.0,
            velocity_scaling: float = 1.0, acceleration_scaling: float = 1.0) -> MotionPlan:
        """Plan a LIN motion: the tool point on the straight line to ``target``."""
        start = np.asarray(q_start, dtype=float)
        refusal = self._endpoint_refusal(start, 'start')
        if refusal is not None:
            return refusal
        values = [*np.asarray(target, dtype=float).ravel(), pitch, roll]
        if len(values) != 5 or not all(math.isfinite(v) for v in values):
            return MotionPlan(MotionStatus.NOT_FINITE, f'the target ({values[:-2]}), pitch '
                                                       f'and roll must be finite')
        plan_limits, hard = self.limits(velocity_scaling, acceleration_scaling)
        # TOPP-RA is second order: a LIN's path acceleration steps, whatever the jerk limits.
        plan_limits, hard = plan_limits.scaled(jerk=None), hard.scaled(jerk=None)
        path = line_path(start, target, pitch, roll, self.arm)
        if isinstance(path, str):
            return MotionPlan(MotionStatus.PATH_INFEASIBLE, path)
        if path.is_empty:    # already there: the motion that stays put
            return self.ptp(start, start, velocity_scaling, acceleration_scaling)
        trouble: Optional[LineRefusal] = path.check(self.collision)
        if trouble is not None:
            return MotionPlan(MotionStatus.PATH_INFEASIBLE, trouble.describe(),
                              fraction=trouble.fraction)
        for _ in range(REPLANS + 1):
            constraints = self.lin_constraints(plan_limits)
            trajectory = (constraints if isinstance(constraints, str)
                          else parameterize(path, constraints))
            if isinstance(trajectory, str):
                return MotionPlan(MotionStatus.PATH_INFEASIBLE, trajectory, fraction=0.0,
                                  limits=plan_limits)
            report = check_trajectory(trajectory, hard, self.dynamics, self.collision)
            if report.collision is not None:    # the dense path was free: a bug, say so
                when, contact = report.collision
                return MotionPlan(MotionStatus.PATH_INFEASIBLE,
                                  f'the LIN motion collides at t = {when:.3f} s: '
                                  f'{contact.describe()}', limits=plan_limits, report=report)
            effort_share = report.ratios['effort'] / (1.0 - EFFORT_MARGIN)
            if report.ok and effort_share <= 1.0:
                return MotionPlan(MotionStatus.OK, '', trajectory, 1.0, plan_limits, report,
                                  path.dense_q[-1])
            plan_limits = _lowered(plan_limits, report, effort_share)
        return MotionPlan(MotionStatus.PATH_INFEASIBLE, _breach_message(report, self.arm),
                          fraction=1.0, limits=plan_limits, report=report)

    def stop(self, plan: MotionPlan, time: float) -> MotionPlan:
        """
        Plan the stop of ``plan``'s motion cancelled at ``time`` [s]: to rest along its path.

        The stop decelerates within the limits the motion was planned under and is checked
        against the arm's limits; a stop that fails its check is still given (there is no
        better one), with PATH_INFEASIBLE and the reason. Its time 0 is the cancel instant.
        """
        trajectory = stop_along(plan.trajectory, float(time), plan.limits)
        if trajectory is None:
            return MotionPlan(MotionStatus.PATH_INFEASIBLE,
                              'the motion cannot come to rest along its path within the '
                              'acceleration limits from here', limits=plan.limits)
        report = check_trajectory(trajectory, MotionLimits.of_arm(self.arm).scaled(jerk=None),
                                  self.dynamics, self.collision)
        status = MotionStatus.OK if report.ok else MotionStatus.PATH_INFEASIBLE
        message = '' if report.ok else _breach_message(report, self.arm)
        return MotionPlan(status, message, trajectory, 1.0, plan.limits, report,
                          trajectory.positions(np.array([trajectory.duration]))[0])


def _lowered(limits: MotionLimits, report: CheckReport, effort_share: float) -> MotionLimits:
    """Return limits lowered by each breached limit's ratio (and REPLAN_EXTRA more)."""
    def factor(ratio: float) -> float:
        return 1.0 if ratio <= 1.0 else 1.0 / ratio - REPLAN_EXTRA

    kinematic = {v.limit for v in report.violations}
    velocity = factor(report.ratios['velocity'] / (1.0 - LIMIT_MARGIN)) if (
        'velocity' in kinematic) else 1.0
    acceleration = min(factor(report.ratios['acceleration'] / (1.0 - LIMIT_MARGIN))
                       if 'acceleration' in kinematic else 1.0,
                       factor(effort_share), factor(report.ratios.get('jerk', 0.0)))
    return limits.scaled(velocity=velocity, acceleration=acceleration, effort=factor(
        effort_share))


def _breach_message(report: CheckReport, arm: ArmConfig) -> str:
    """Return why a plan failed its check after every replan."""
    if report.violations:
        return 'no motion within the limits: ' + '; '.join(
            v.describe(arm.joint_names) for v in report.violations)
    return (f'no motion within the effort limits less their {EFFORT_MARGIN:.0%} headroom '
            f'(needs {report.ratios["effort"]:.1%} of a limit)')
