"""
Planned joint trajectories, the limits they are planned under, and the check after planning.

A trajectory is anything with a ``duration`` [s], ``sample(times)`` giving joint positions
q [rad], velocities qd [rad/s] and accelerations qdd [rad/s^2], each (N, 5), at times (N,) [s]
from its start, and ``positions(times)`` giving q alone; before 0 and after the duration it
holds its end states at rest.

:func:`check_trajectory` re-checks a trajectory independently of how it was planned: it takes
only the positions on a fine time grid, differentiates them by finite differences (central,
second order), and compares the result with every limit of the configuration: position,
velocity, acceleration, jerk (when set) and effort, the effort by the rigid-body model's
inverse dynamics plus friction on those finite-difference velocities and accelerations. Then it
checks collisions along the grid by conservative advancement: from each checked sample it skips
only as far as no point of the arm can move half the clearance there (a bound from each
joint's sweep radius), so that no pair of bodies can meet unseen between checked samples. (The
bound sums each joint's change from grid sample to grid sample; a joint that reverses within
one step moves a*h^2/8 more, 0.03 mrad at 10 rad/s^2 and 5 ms: micrometres at the tool.)
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Optional, Protocol, Sequence

from arm_kinematics.core.config import ArmConfig, is_real_number
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.motion.collision import CollisionModel, Contact
import numpy as np

# Planned motions keep this fraction below each kinematic limit (the mock refuses a trajectory
# with any velocity above the limit, and the check's finite differences round) [1].
LIMIT_MARGIN = 0.02
# ... and this fraction below each effort limit: headroom for the feedback that corrects the
# real arm's deviation from the nominal model [1].
EFFORT_MARGIN = 0.2
# Time step of the check's grid [s].
CHECK_STEP_S = 0.005
# Relative slack of the check for the finite differences' rounding [1].
CHECK_TOLERANCE = 1e-6
# Spacing of the points a trajectory is sent as (trajectory_msgs/JointTrajectory) [s].
POINT_STEP_S = 0.01


class Trajectory(Protocol):
    """A joint trajectory that ends at rest: see the module docstring."""

    duration: float

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Return q (N, 5) at times (N,) [s]."""

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q, qd, qdd, each (N, 5), at times (N,) [s]."""


@dataclasses.dataclass(frozen=True)
class MotionLimits:
    """
    Per-joint limits (5,) a motion is planned under or checked against.

    Position ``lower``/``upper`` [rad], velocity [rad/s], acceleration [rad/s^2], effort [N m],
    jerk [rad/s^3] (None: unlimited).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray
    jerk: Optional[np.ndarray] = None

    @classmethod
    def of_arm(cls, arm: ArmConfig, velocity_scaling: float = 1.0,
               acceleration_scaling: float = 1.0, margin: float = 0.0,
               effort_margin: float = 0.0) -> 'MotionLimits':
        """
        Return the arm's limits, the velocity and acceleration (and jerk) ones scaled.

        ``velocity_scaling`` and ``acceleration_scaling`` in (0, 1] as MoveIt's (the jerk
        limit scales with the acceleration's); ``margin`` and ``effort_margin``: fractions kept
        below the kinematic and the effort limits. ValueError for a scaling outside (0, 1].
        """
        for name, value in (('velocity_scaling', velocity_scaling),
                            ('acceleration_scaling', acceleration_scaling)):
            if not (is_real_number(value) and 0.0 < value <= 1.0):
                raise ValueError(f'{name} must be in (0, 1], got {value!r}')
        keep = 1.0 - margin
        jerk = None if arm.jerk is None else np.array(arm.jerk) * acceleration_scaling * keep
        return cls(np.array(arm.lower), np.array(arm.upper),
                   np.array(arm.velocity) * velocity_scaling * keep,
                   np.array(arm.acceleration) * acceleration_scaling * keep,
                   np.array(arm.effort) * (1.0 - effort_margin), jerk)

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0, effort: float = 1.0,
               jerk: Optional[float] = 1.0) -> 'MotionLimits':
        """
        Return these limits with velocity, acceleration and effort multiplied.

        The jerk limits scale with the acceleration's and by ``jerk``; ``jerk=None`` drops them.
        """
        return dataclasses.replace(
            self, velocity=self.velocity * velocity, acceleration=self.acceleration * acceleration,
            effort=self.effort * effort,
            jerk=None if self.jerk is None or jerk is None else self.jerk * acceleration * jerk)


class Violation(NamedTuple):
    """The worst breach of one limit: which, where (time [s], joint) and by how much."""

    limit: str
    time: float
    joint: int
    value: float
    bound: float

    def describe(self, names: Sequence[str]) -> str:
        """Return a sentence naming the limit, the joint and the time."""
        return (f'{self.limit} of {names[self.joint]} at t = {self.time:.3f} s: '
                f'{self.value:.6g} beyond {self.bound:.6g}')


class CheckReport(NamedTuple):
    """
    What :func:`check_trajectory` found.

    Each limit's worst ratio to its bound, the breaches, the first collision (time [s] and
    pair), the grid's size and how many configurations were checked for collision.
    """

    ratios: dict
    violations: tuple[Violation, ...]
    collision: Optional[tuple[float, Contact]]
    samples: int
    collision_checks: int

    @property
    def ok(self) -> bool:
        """Return True when the trajectory breaks no limit and collides nowhere."""
        return not self.violations and self.collision is None


def trajectory_points(trajectory: Trajectory, step: float = POINT_STEP_S
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the points to send a trajectory as: times (N,) [s] from its start, q, qd, qdd (N, 5).

    A point every ``step`` [s] and one at the end (at rest), none within half a step before
    it (a sliver of a last segment); a motion of no duration is one point. Between the points
    a quintic Hermite interpolation of positions, velocities and accelerations (what a
    joint_trajectory_controller does with all three) follows the planned motion closely: the
    planned accelerations are piecewise smooth.
    """
    if not step > 0.0:
        raise ValueError(f'step must be > 0 s, got {step!r}')
    times = np.arange(0.0, trajectory.duration, step)
    times = np.append(times[times < trajectory.duration - 0.5 * step], trajectory.duration)
    return (times, *trajectory.sample(times))


def check_trajectory(trajectory: Trajectory, limits: MotionLimits,
                     dynamics: RigidBodyArm, collision: Optional[CollisionModel] = None,
                     step: float = CHECK_STEP_S) -> CheckReport:
    """
    Check a trajectory on a grid of ``step`` [s] against ``limits`` and for collisions.

    Velocities, accelerations and jerks are finite differences of the sampled positions only;
    effort is ``dynamics``' inverse dynamics plus friction on them. ``limits`` are the bounds
    to hold (usually the configured ones, scaled, without the planning margin).
    """
    if trajectory.duration > 0.0:
        count = max(int(math.ceil(trajectory.duration / step)), 2) + 1
        times = np.linspace(0.0, trajectory.duration, count)
        h = times[1] - times[0]
        q = trajectory.positions(times)
        qd = np.gradient(q, h, axis=0, edge_order=2)
        qdd = np.empty_like(q)
        qdd[1:-1] = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / (h * h)
        qdd[0], qdd[-1] = qdd[1], qdd[-2]
    else:   # no motion: the arm held at rest where it is
        count, times = 1, np.zeros(1)
        q = trajectory.positions(times)
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
    effort = np.array([dynamics.inverse_dynamics(*row) for row in zip(q, qd, qdd)])
    effort += dynamics.friction(qd)
    checks = [('velocity', np.abs(qd), limits.velocity), ('acceleration', np.abs(qdd),
                                                          limits.acceleration),
              ('effort', np.abs(effort), limits.effort)]
    if limits.jerk is not None and count > 4:
        h = times[1] - times[0]
        jerk = np.zeros_like(q)
        jerk[1:-2] = (q[3:] - 3.0 * q[2:-1] + 3.0 * q[1:-2] - q[:-3]) / h ** 3
        checks.append(('jerk', np.abs(jerk), limits.jerk))
    ratios, violations = {}, []
    slack = 1.0 + CHECK_TOLERANCE
    for name, values, bound in checks:
        ratio = values / bound
        ratios[name] = float(ratio.max())
        if ratios[name] > slack:
            row, joint = np.unravel_index(np.argmax(ratio), ratio.shape)
            violations.append(Violation(name, float(times[row]), int(joint),
                                        float(values[row, joint]), float(bound[joint])))
    for name, beyond, bound in (('lower position', limits.lower - q, limits.lower),
                                ('upper position', q - limits.upper, limits.upper)):
        if beyond.max() > 0.0:
            row, joint = np.unravel_index(np.argmax(beyond), beyond.shape)
            violations.append(Violation(name, float(times[row]), int(joint),
                                        float(q[row, joint]), float(bound[joint])))
    contact, checked = None, 0
    if collision is not None:
        index, hit, checked = first_collision(q, collision)
        contact = None if hit is None else (float(times[index]), hit)
    return CheckReport(ratios, tuple(violations), contact, count, checked)


def first_collision(q: np.ndarray,
                    collision: CollisionModel) -> tuple[int, Optional[Contact], int]:
    """
    Return the first colliding row of q (N, 5) and its pair (or -1, None) and the checks made.

    Conservative advancement: at a sample where the closest pair is d apart, no point of the
    arm moves by d/2 before the last sample it skips to, so no pair closes the gap in between
    (whatever the motion between the samples); where d/2 is less than one step of the grid,
    the next sample is checked.
    """
    moved = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(q, axis=0)) @ collision.sweep_radii)))
    last, index, checks = len(q) - 1, 0, 0
    while True:
        contact = collision.closest(q[index])
        checks += 1
        if contact.colliding:
            return index, contact, checks
        if index == last:
            return -1, None, checks
        reach = int(np.searchsorted(moved, moved[index] + 0.5 * contact.distance, 'right')) - 1
        index = min(max(reach, index + 1), last)
