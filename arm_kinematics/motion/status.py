"""
Why a motion (or a collision-free IK answer) was refused: one code list for the planner and nodes.

The values continue the SolveIK / SolvePoseIK error codes
(:class:`~arm_kinematics.core.kinematics.IKStatus` 0-4, INVALID_SEED 5, INVALID_TARGET 6).
"""

from __future__ import annotations

import enum

from arm_kinematics.core.kinematics import IKStatus


class MotionStatus(enum.IntEnum):
    """Outcome codes: IK's, then a colliding configuration, then a motion that cannot be made."""

    OK = 0
    NOT_FINITE = 1
    OUT_OF_REACH = 2
    INSIDE_OFFSET_CYLINDER = 3
    JOINT_LIMITS = 4
    INVALID_SEED = 5
    INVALID_TARGET = 6
    # Every IK branch for the target collides (the message names a pair of bodies).
    COLLISION = 7
    # No trajectory within the limits reaches the target (where, why and the feasible fraction
    # of the path are in the result).
    PATH_INFEASIBLE = 8
    # The motion ran, but the arm did not settle at the target in time (move_to).
    NOT_REACHED = 9
    # The goal was canceled; the arm stopped along its path (move_to).
    CANCELED = 10
    # The goal itself is malformed: NaN, a scaling outside (0, 1], an unknown motion (move_to).
    INVALID_GOAL = 11


def from_ik(status: IKStatus) -> MotionStatus:
    """Return the motion code of an IK status (the same number)."""
    return MotionStatus(int(status))
