"""
LIN: the tool point on a straight line, pitch and roll interpolated, timed by TOPP-RA.

The path, for s in [0, 1] (frames base_link; [m], [rad])::

    p(s) = p0 + s (p1 - p0),   pitch(s) = pitch0 + s dpitch,   roll(s) = roll0 + s droll

with p0, pitch0 = q1 + q2 + q3 and roll0 = q4 the start configuration's, and dpitch, droll the
shortest turns to the target's (droll the longer way round where the shorter passes the roll
joint's limit). q(s) is the closed-form IK of that pose on the branch the start
configuration lies on, throughout (:func:`~arm_kinematics.core.kinematics.ik_batch`'s column of
that branch), each joint unwrapped onto a dense sampling of the path so that it never jumps by
a turn. Its derivatives q'(s), q''(s) are central differences of the exact IK; the tool point
is on the line at every s, not only at samples.

The dense path is first checked: where the IK fails (out of reach, inside the offset cylinder,
beyond a joint limit), where the elbow comes within ``SINGULAR_ELBOW_RAD`` of straight (the
workspace boundary's singularity), where the joints would jump (a singularity or a flip
between branches) and where the arm collides, the line is refused, naming the point, the
reason and the fraction of the line before it, as MoveIt's ``compute_cartesian_path`` does.

Then TOPP-RA (Pham and Pham, "A new approach to time-optimal path parameterization based on
reachability analysis", IEEE T-RO 2018; the ``toppra`` package) finds the fastest s(t) from
rest to rest under the joint velocity, acceleration and torque limits, the torques by the
rigid-body model's inverse dynamics. TOPP-RA's torque constraint has Coulomb friction but no
viscous term, so the torque limit it is given is lowered by the viscous torque at the
velocity limit. Between its grid points s(t) has constant path acceleration.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional, Sequence

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.kinematics import Branch, fk_position, ik_batch, IKStatus, TWO_PI
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.motion.collision import CollisionModel, Contact
from arm_kinematics.motion.trajectory import first_collision, MotionLimits
import numpy as np

# Dense path: samples no farther apart than this along the line [m] ...
LINE_STEP_M = 0.001
# ... nor than this in pitch or roll [rad]; and at least this many intervals.
ANGLE_STEP_RAD = 0.005
MIN_INTERVALS = 20
# TOPP-RA's grid: one point per this much of the line [m] (or per ANGLE_STEP_RAD * 5), at
# least MIN_GRID intervals. Its limits hold at the grid points; between them the check after
# planning (and, if need be, a replan with lower limits) keeps them.
GRID_STEP_M = 0.006
MIN_GRID = 20
# Step of the central differences of q(s) (s in [0, 1]) [1].
DERIVATIVE_STEP = 1e-5
# The elbow this close to straight is singular: the path stops there [rad].
SINGULAR_ELBOW_RAD = 0.02
# Between two dense samples no joint may turn more than this [rad] (else: a jump) ...
MAX_JOINT_STEP_RAD = 0.05
# ... blamed on the stretched elbow when it is this close to straight [rad].
NEAR_STRAIGHT_ELBOW_RAD = 0.3
# A line shorter than this that turns less than this is no motion at all [m], [rad].
EMPTY_LINE_M = 1e-9
EMPTY_TURN_RAD = 1e-9
# The start configuration lies on the branch whose IK answer is this close to it [rad].
BRANCH_MATCH_RAD = 1e-6


class LineRefusal(NamedTuple):
    """Why the line cannot be followed: where (s in [0, 1], the point [m]), why, how far."""

    fraction: float
    point: tuple[float, float, float]
    reason: str
    status: IKStatus | None = None
    contact: Optional[Contact] = None

    def describe(self) -> str:
        """Return a sentence naming the point, the reason and the feasible fraction."""
        x, y, z = self.point
        return (f'the line is feasible for {100.0 * self.fraction:.1f} % of its length: at '
                f'({x:.4f}, {y:.4f}, {z:.4f}) m {self.reason}')


class LinePath:
    """
    q(s) (5,) [rad] along the line, on one IK branch, unwrapped: see the module docstring.

    toppra's AbstractGeometricPath interface, duck-typed: toppra (and the matplotlib it
    imports, a second of CPU) is imported only when a line is timed, not by every process
    that imports the planner.
    """

    def __init__(self, arm: ArmConfig, start: np.ndarray, end: np.ndarray, pitch: float,
                 turn_pitch: float, roll: float, turn_roll: float, branch: Branch,
                 q_start: np.ndarray) -> None:
        self.arm, self.branch = arm, branch
        self.start, self.end = start, end
        self.pitch, self.turn_pitch, self.roll, self.turn_roll = pitch, turn_pitch, roll, turn_roll
        length = float(np.linalg.norm(end - start))
        intervals = max(int(math.ceil(length / LINE_STEP_M)),
                        int(math.ceil(max(abs(turn_pitch), abs(turn_roll)) / ANGLE_STEP_RAD)),
                        MIN_INTERVALS)
        self.dense_s = np.linspace(0.0, 1.0, intervals + 1)
        raw, self.dense_status = self._solve(self.dense_s)
        # Unwrap along the dense path, starting on q_start exactly (whole turns only).
        self.dense_q = np.unwrap(raw, axis=0)
        self.dense_q += TWO_PI * np.round((q_start - self.dense_q[0]) / TWO_PI)
        self._cache: dict = {}

    @property
    def is_empty(self) -> bool:
        """Return True when the line has no length and turns neither pitch nor roll."""
        return (float(np.linalg.norm(self.end - self.start)) <= EMPTY_LINE_M
                and max(abs(self.turn_pitch), abs(self.turn_roll)) <= EMPTY_TURN_RAD)

    @property
    def dof(self) -> int:
        """Return the number of joints."""
        return 5

    @property
    def path_interval(self) -> np.ndarray:
        """Return s's interval [0, 1]."""
        return np.array((0.0, 1.0))

    def pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the tool point (N, 3) [m], pitch and roll (N,) [rad] at s (N,)."""
        s = np.asarray(s, dtype=float)
        return (self.start + s[:, None] * (self.end - self.start),
                self.pitch + s * self.turn_pitch, self.roll + s * self.turn_roll)

    def _solve(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return this branch's IK (N, 5) at s (NaN where none) and IK's status per point."""
        points, pitch, roll = self.pose(s)
        answer = ik_batch(points, self.arm, pitch, roll)
        q = answer.solutions[:, int(self.branch)]
        status = np.where(answer.valid[:, int(self.branch)], IKStatus.OK,
                          np.where(answer.status == IKStatus.OK, IKStatus.JOINT_LIMITS,
                                   answer.status))
        return q, status

    def positions(self, s: np.ndarray) -> np.ndarray:
        """Return q(s) (N, 5) [rad], unwrapped onto the dense path."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        q, _ = self._solve(s)
        reference = np.column_stack([np.interp(s, self.dense_s, self.dense_q[:, j])
                                     for j in range(5)])
        return q + TWO_PI * np.round((reference - q) / TWO_PI)

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q(s), q'(s), q''(s), each (N, 5), by central differences of the exact IK."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        h = DERIVATIVE_STEP
        # Keep the three points inside [0, 1]: shift the stencil at the ends (one-sided there).
        middle = np.clip(s, h, 1.0 - h)
        n = len(s)
        ends = np.flatnonzero(s != middle)
        q = self.positions(np.concatenate((middle - h, middle, middle + h, s[ends])))
        below, centre, above = q[:n], q[n:2 * n], q[2 * n:3 * n]
        first = (above - below) / (2.0 * h)
        second = (above - 2.0 * centre + below) / (h * h)
        # At the ends the stencil is centred h away: q there exactly, q' moved back along q''.
        centre[ends] = q[3 * n:]
        first[ends] += second[ends] * (s[ends] - middle[ends])[:, None]
        return centre, first, second

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        """Return q(s), q'(s) or q''(s) (toppra's interface), cached per grid."""
        s = np.atleast_1d(np.asarray(path_positions, dtype=float))
        key = s.tobytes()
        if key not in self._cache:
            self._cache = {key: self.derivatives(s)}
        value = self._cache[key][order]
        return value if np.ndim(path_positions) else value[0]

    def eval(self, s):  # noqa: A003 (toppra's name)
        """Return q(s) [rad] (toppra's interface)."""
        return self(s, 0)

    def evald(self, s):
        """Return q'(s) [rad] (toppra's interface)."""
        return self(s, 1)

    def evaldd(self, s):
        """Return q''(s) [rad] (toppra's interface)."""
        return self(s, 2)

    @property
    def waypoints(self) -> None:
        """Return None, toppra's answer for a path without waypoints."""
        return None

    def check(self, collision: Optional[CollisionModel]) -> Optional[LineRefusal]:
        """Return why the dense path cannot be followed (IK, singularity, jump, collision)."""
        s, q = self.dense_s, self.dense_q
        points = self.pose(s)[0]

        def refusal(index: int, reason: str, **extra) -> LineRefusal:
            return LineRefusal(float(s[max(index - 1, 0)]), tuple(points[index]), reason,
                               **extra)

        bad = np.flatnonzero(self.dense_status != IKStatus.OK)
        first_bad = int(bad[0]) if len(bad) else len(s)
        singular = np.flatnonzero(np.abs(q[:first_bad, 2]) < SINGULAR_ELBOW_RAD)
        steps = np.abs(np.diff(q[:first_bad], axis=0)).max(axis=1, initial=0.0)
        jumps = np.flatnonzero(steps > MAX_JOINT_STEP_RAD) + 1
        beyond = np.flatnonzero(((q[:first_bad] < np.array(self.arm.lower) - 1e-9)
                                 | (q[:first_bad] > np.array(self.arm.upper) + 1e-9)).any(axis=1))
        found = []
        if len(bad):
            status = IKStatus(int(self.dense_status[first_bad]))
            words = {IKStatus.OUT_OF_REACH: 'leaves the workspace (out of reach)',
                     IKStatus.INSIDE_OFFSET_CYLINDER: 'enters the offset cylinder about the '
                                                      'base axis',
                     IKStatus.JOINT_LIMITS: f'the {self.branch.name} branch the motion started '
                                            'on breaks a joint limit'}
            found.append(refusal(first_bad, words.get(status, status.name), status=status))
        if len(singular):
            index = int(singular[0])
            found.append(refusal(index, 'the elbow is straight: a singularity at the edge of '
                                        'the workspace' + (' (a LIN cannot start there: move '
                                                           'by PTP first)' if index == 0 else '')))
        if len(jumps):
            index = int(jumps[0])
            if abs(q[index, 2]) < NEAR_STRAIGHT_ELBOW_RAD:
                why = ('the joints would race as the elbow straightens: near the singularity '
                       'at the edge of the workspace')
            else:
                why = 'the joints would jump (a singularity or a flip of branch)'
            found.append(refusal(index, why))
        if len(beyond):
            joint = int(np.flatnonzero(
                (q[beyond[0]] < self.arm.lower) | (q[beyond[0]] > self.arm.upper))[0])
            found.append(refusal(int(beyond[0]), f'{self.arm.joint_names[joint]} would turn '
                                                 'past its limit', status=IKStatus.JOINT_LIMITS))
        end = min([first_bad, *(round(r.fraction * (len(s) - 1)) + 1 for r in found)])
        if collision is not None and end > 0:
            index, contact, _ = first_collision(q[:end], collision)
            if contact is not None:
                found.append(refusal(index, contact.describe(), contact=contact))
        return min(found, key=lambda r: r.fraction) if found else None


def start_branch(q_start: np.ndarray, arm: ArmConfig) -> Optional[Branch]:
    """Return the IK branch q_start (5,) [rad] lies on, or None (not on any, numerically)."""
    point = fk_position(q_start, arm)
    pitch = float(q_start[1] + q_start[2] + q_start[3])
    answer = ik_batch(point[None, :], arm, pitch, float(q_start[4]))
    best, best_error = None, BRANCH_MATCH_RAD
    for branch in Branch:
        if not answer.valid[0, int(branch)]:
            continue
        difference = answer.solutions[0, int(branch)] - q_start
        error = float(np.abs(np.remainder(difference + math.pi, TWO_PI) - math.pi).max())
        if error <= best_error:
            best, best_error = branch, error
    return best


def line_path(q_start: Sequence[float], target: Sequence[float], pitch: float, roll: float,
              arm: ArmConfig) -> LinePath | str:
    """Return the LIN path from q_start (5,) [rad] to the target pose, or why there is none."""
    q_start = np.asarray(q_start, dtype=float)
    branch = start_branch(q_start, arm)
    if branch is None:
        return 'the start configuration lies on no IK branch (numerically singular)'
    start = fk_position(q_start, arm)
    pitch0 = float(q_start[1] + q_start[2] + q_start[3])
    turn_pitch = math.remainder(float(pitch) - pitch0, TWO_PI)
    # The roll joint turns the shorter way, unless that passes its limit and the longer does not.
    shortest = math.remainder(float(roll) - float(q_start[4]), TWO_PI)
    turns = sorted((shortest, shortest - math.copysign(TWO_PI, shortest)), key=abs)
    inside = [t for t in turns if arm.lower[4] <= q_start[4] + t <= arm.upper[4]]
    turn_roll = (inside or turns)[0]
    return LinePath(arm, start, np.asarray(target, dtype=float), pitch0, turn_pitch,
                    float(q_start[4]), turn_roll, branch, q_start)


class PathTrajectory:
    """
    q(s(t)) on a path, s(t) from TOPP-RA: constant path acceleration between grid points.

    ``path``: a :class:`LinePath` (or any path with its ``positions`` and ``derivatives``, such
    as a PTP's :class:`~arm_kinematics.motion.ptp.JointLine`); ``grid`` (K+1,) path positions,
    ``speed`` (K+1,) ds/dt there [1/s], ``acceleration`` (K,) d2s/dt2 on each interval
    [1/s^2]; ``times`` (K+1,) [s] at the grid points.
    """

    def __init__(self, path: 'LinePath', grid: np.ndarray, speed: np.ndarray,
                 acceleration: np.ndarray) -> None:
        self.path, self.grid = path, grid
        self.speed = np.maximum(speed, 0.0)
        # Each interval's time from its mean speed (exact for constant path acceleration).
        mean = 0.5 * (self.speed[1:] + self.speed[:-1])
        steps = np.diff(grid) / mean
        self.times = np.concatenate(([0.0], np.cumsum(steps)))
        # The acceleration that ends each interval on the next grid point's speed exactly.
        self.acceleration = np.diff(self.speed) / steps
        self.duration = float(self.times[-1])

    def path_state(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return s, ds/dt, d2s/dt2 (N,) at times (N,) [s]."""
        times = np.clip(np.asarray(times, dtype=float), 0.0, self.duration)
        index = np.clip(np.searchsorted(self.times, times, side='right') - 1, 0,
                        len(self.acceleration) - 1)
        tau = times - self.times[index]
        sdd = self.acceleration[index]
        s = self.grid[index] + tau * (self.speed[index] + 0.5 * sdd * tau)
        sd = self.speed[index] + sdd * tau
        at_end = times >= self.duration
        sd[at_end], sdd[at_end], s[at_end] = 0.0, 0.0, self.grid[-1]
        return np.clip(s, self.grid[0], self.grid[-1]), sd, sdd

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Return q (N, 5) at times (N,) [s]."""
        return self.path.positions(self.path_state(times)[0])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q, qd, qdd (N, 5) at times (N,) [s]."""
        s, sd, sdd = self.path_state(times)
        q, first, second = self.path.derivatives(s)
        return q, first * sd[:, None], first * sdd[:, None] + second * (sd * sd)[:, None]


def import_toppra() -> None:
    """
    Import toppra, a second of CPU with the matplotlib it imports (see LinePath).

    motion_node calls it before it takes a LIN goal's start sample, so that the first line's
    planning does not eat into the trajectory's lead time.
    """
    import toppra.algorithm  # noqa: F401
    import toppra.constraint  # noqa: F401


def toppra_constraints(limits: MotionLimits, dynamics: RigidBodyArm) -> list | str:
    """
    Return TOPP-RA's joint velocity, acceleration and torque constraints, or why none.

    Build them once per set of limits and reuse them: their constructors format their limits
    into text with numpy's array printer, which costs more than a whole parameterisation.
    """
    import toppra.constraint      # here, not at start-up: see LinePath

    torque = limits.effort - dynamics.damping * limits.velocity
    if np.any(torque <= 0.0):
        return 'the effort limits do not cover the viscous friction at the velocity limits'
    return [
        toppra.constraint.JointVelocityConstraint(limits.velocity),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack((-limits.acceleration, limits.acceleration))),
        toppra.constraint.JointTorqueConstraint(
            dynamics.inverse_dynamics, np.column_stack((-torque, torque)), dynamics.coulomb,
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation),
    ]


def parameterize(path: LinePath, constraints: list) -> PathTrajectory | str:
    """Return TOPP-RA's time-optimal trajectory along the path, or why there is none."""
    import toppra.algorithm       # here, not at start-up: see LinePath

    length = float(np.linalg.norm(path.end - path.start))
    intervals = max(int(math.ceil(length / GRID_STEP_M)),
                    int(math.ceil(max(abs(path.turn_pitch), abs(path.turn_roll))
                                  / (5.0 * ANGLE_STEP_RAD))), MIN_GRID)
    grid = np.linspace(0.0, 1.0, intervals + 1)
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                       solver_wrapper='seidel',
                                       parametrizer='ParametrizeConstAccel')
    sdd, sd, _ = instance.compute_parameterization(0.0, 0.0)
    if sd is None or np.any(np.isnan(sd)):
        return f'TOPP-RA found no timing within the limits ({instance.problem_data.return_code})'
    return PathTrajectory(path, grid, np.asarray(sd, dtype=float), np.asarray(sdd, dtype=float))
