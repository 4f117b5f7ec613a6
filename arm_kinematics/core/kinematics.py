"""
Forward and closed-form inverse kinematics of the 5-joint arm (plain numpy, no ROS).

Chain, frames base_link -> tool (REP-103: x forward, y left, z up)::

    T_base_tool = Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2)
                . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4)

Joints ``q = (base_yaw, shoulder, elbow, wrist_pitch, wrist_roll)`` [rad]. A positive shoulder,
elbow or wrist pitch angle tips the link downwards (``Ry`` maps x onto -z). The tool axis is the
last frame's x axis; the approach pitch ``phi = q1 + q2 + q3`` tilts it from horizontal
(``phi = pi/2``: straight down) and ``q4`` rolls about it. Since every pitch joint turns about y,
the tool orientation is ``Rz(q0) Ry(phi) Rx(q4)`` and the two ``Dy(d1)`` offsets keep the arm's
plane ``2*d1`` to the side of the base axis.

Arrays: one joint vector has shape (5,), a batch (N, 5); a pose is (4, 4), a batch (N, 4, 4);
positions [m] are (3,) or (N, 3); quaternions are (x, y, z, w) as in geometry_msgs.

Batched, public API: :func:`fk_base_to_tool_batch`, :func:`fk_position_quaternion_batch` and
:func:`ik_batch` answer (N, ...) arrays as their single-case twins answer one (the same
numbers: the tests compare them), in chunks of CHUNK_ROWS rows on one shared thread pool
(numpy releases the GIL). The motion planner's LIN solves its path with :func:`ik_batch`;
``make bench`` measures them.

Worked example (default arm, every joint at zero; these numbers are a test case)::

    >>> from arm_kinematics.core.config import default_config
    >>> fk_position(np.zeros(5), default_config()).round(6).tolist()
    [0.48, 0.04, 0.13]
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import enum
import math
import os
from typing import Callable, NamedTuple, Optional, Sequence

from arm_kinematics.core.config import ArmConfig
import numpy as np

# Approach pitch that points the tool straight down (doc/derivation.md's case) [rad].
TOOL_DOWN_PITCH = math.pi / 2
# A target this close outside the reachable set (|cos(elbow)| - 1) is taken as on its boundary.
REACH_TOLERANCE = 1e-12
# A joint value this far past a limit (rounding) is clamped onto the limit [rad].
LIMIT_TOLERANCE = 1e-9
# Two solutions closer than this in every joint are the same one (a degenerate branch) [rad].
DUPLICATE_TOLERANCE = 1e-9
TWO_PI = 2.0 * math.pi
# Orientation errors this close count as equal when choosing between base yaws [rad].
ORIENTATION_TIE_TOLERANCE = 1e-12


class IKStatus(enum.IntEnum):
    """Why an IK target has (or has no) solution; values equal the SolveIK error codes."""

    OK = 0
    NOT_FINITE = 1
    OUT_OF_REACH = 2
    INSIDE_OFFSET_CYLINDER = 3
    JOINT_LIMITS = 4


class Branch(enum.IntEnum):
    """
    Solution branches, in the default order of preference.

    FRONT: the arm's plane faces the target (positive reach); BACK: the base turned half a turn,
    reaching over the top. UP/DOWN: the elbow above/below the line from shoulder to wrist.
    """

    FRONT_UP = 0
    FRONT_DOWN = 1
    BACK_UP = 2
    BACK_DOWN = 3


BRANCH_COUNT = len(Branch)


# ---------------------------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------------------------

def fk_base_to_tool(q: Sequence[float], arm: ArmConfig) -> np.ndarray:
    """Pose of the tool in base_link, T_base_tool (4, 4), for one joint vector q (5,) [rad]."""
    q0, q1, q2, q3, q4 = (float(v) for v in q)
    c0, s0 = math.cos(q0), math.sin(q0)
    c1, s1 = math.cos(q1), math.sin(q1)
    c12, s12 = math.cos(q1 + q2), math.sin(q1 + q2)
    phi = q1 + q2 + q3
    cp, sp = math.cos(phi), math.sin(phi)
    c4, s4 = math.cos(q4), math.sin(q4)
    reach = arm.l1 * c1 + arm.l2 * c12 + arm.l3 * cp + arm.d2 * sp
    side = 2.0 * arm.d1
    height = arm.l0 - arm.l1 * s1 - arm.l2 * s12 - arm.l3 * sp + arm.d2 * cp
    # Rz(q0) applied to the rows of Ry(phi) Rx(q4):
    #   [[cp, sp s4, sp c4], [0, c4, -s4], [-sp, cp s4, cp c4]].
    sps4, spc4 = sp * s4, sp * c4
    return np.array((
        (c0 * cp, c0 * sps4 - s0 * c4, c0 * spc4 + s0 * s4, c0 * reach - s0 * side),
        (s0 * cp, s0 * sps4 + c0 * c4, s0 * spc4 - c0 * s4, s0 * reach + c0 * side),
        (-sp, cp * s4, cp * c4, height),
        (0.0, 0.0, 0.0, 1.0),
    ))


def fk_base_to_tool_batch(q: np.ndarray, arm: ArmConfig) -> np.ndarray:
    """Poses T_base_tool (N, 4, 4) for joint vectors q (N, 5) [rad]; vectorised."""
    q = _as_batch(q, 5, 'joint vectors')
    poses = np.empty((q.shape[0], 4, 4))
    _run_in_chunks(lambda rows: _fk_rows(q[rows], arm, poses[rows]), q.shape[0])
    return poses


def _fk_rows(q: np.ndarray, arm: ArmConfig, poses: np.ndarray) -> None:
    """Fill poses (n, 4, 4) for one chunk q (n, 5) of :func:`fk_base_to_tool_batch`."""
    q0, q1, q2, q3, q4 = q.T
    c0, s0 = np.cos(q0), np.sin(q0)
    q12 = q1 + q2
    phi = q12 + q3
    cp, sp = np.cos(phi), np.sin(phi)
    c4, s4 = np.cos(q4), np.sin(q4)
    reach = arm.l1 * np.cos(q1) + arm.l2 * np.cos(q12) + arm.l3 * cp + arm.d2 * sp
    side = 2.0 * arm.d1
    sps4, spc4 = sp * s4, sp * c4
    poses[:, 0, 0] = c0 * cp
    poses[:, 0, 1] = c0 * sps4 - s0 * c4
    poses[:, 0, 2] = c0 * spc4 + s0 * s4
    poses[:, 0, 3] = c0 * reach - s0 * side
    poses[:, 1, 0] = s0 * cp
    poses[:, 1, 1] = s0 * sps4 + c0 * c4
    poses[:, 1, 2] = s0 * spc4 - c0 * s4
    poses[:, 1, 3] = s0 * reach + c0 * side
    poses[:, 2, 0] = -sp
    poses[:, 2, 1] = cp * s4
    poses[:, 2, 2] = cp * c4
    poses[:, 2, 3] = (arm.l0 - arm.l1 * np.sin(q1) - arm.l2 * np.sin(q12) - arm.l3 * sp
                      + arm.d2 * cp)
    poses[:, 3, :3] = 0.0
    poses[:, 3, 3] = 1.0


def fk_position(q: Sequence[float], arm: ArmConfig) -> np.ndarray:
    """Tool position (3,) in base_link [m] for one joint vector q (5,) [rad]."""
    return fk_base_to_tool(q, arm)[:3, 3].copy()


def fk_position_quaternion(q: Sequence[float], arm: ArmConfig) -> tuple[np.ndarray, np.ndarray]:
    """Tool position (3,) [m] and orientation quaternion (x, y, z, w) in base_link."""
    q0, q1, q2, q3, q4 = (float(v) for v in q)
    return fk_position(q, arm), _quaternion_zyx(q0, q1 + q2 + q3, q4)


def fk_position_quaternion_batch(q: np.ndarray, arm: ArmConfig) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) [m] and quaternions (N, 4) (x, y, z, w) for q (N, 5) [rad]."""
    q = _as_batch(q, 5, 'joint vectors')
    positions = fk_base_to_tool_batch(q, arm)[:, :3, 3].copy()
    hz, hy, hx = 0.5 * q[:, 0], 0.5 * (q[:, 1] + q[:, 2] + q[:, 3]), 0.5 * q[:, 4]
    cz, sz, cy, sy = np.cos(hz), np.sin(hz), np.cos(hy), np.sin(hy)
    cx, sx = np.cos(hx), np.sin(hx)
    aw, ax, ay, az = cy * cx, cy * sx, sy * cx, -sy * sx
    quats = np.stack((cz * ax - sz * ay, cz * ay + sz * ax, cz * az + sz * aw, cz * aw - sz * az),
                     axis=1)
    return positions, quats


def _quaternion_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cz, sz = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cy, sy = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cx, sx = math.cos(0.5 * roll), math.sin(0.5 * roll)
    aw, ax, ay, az = cy * cx, cy * sx, sy * cx, -sy * sx   # Ry(pitch) Rx(roll)
    return np.array((cz * ax - sz * ay, cz * ay + sz * ax, cz * az + sz * aw, cz * aw - sz * az))


def quaternion_to_matrix(quat: Sequence[float]) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quat)
    return np.array((
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    ))


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Homogeneous translation D (4, 4) [m]."""
    matrix = np.eye(4)
    matrix[:3, 3] = (x, y, z)
    return matrix


def rotation_x(angle: float) -> np.ndarray:
    """Homogeneous rotation Rx(angle) (4, 4) [rad], as written in doc/derivation.md."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array(((1, 0, 0, 0), (0, c, -s, 0), (0, s, c, 0), (0, 0, 0, 1.0)))


def rotation_y(angle: float) -> np.ndarray:
    """Homogeneous rotation Ry(angle) (4, 4) [rad], as written in doc/derivation.md."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array(((c, 0, s, 0), (0, 1, 0, 0), (-s, 0, c, 0), (0, 0, 0, 1.0)))


def rotation_z(angle: float) -> np.ndarray:
    """Homogeneous rotation Rz(angle) (4, 4) [rad], as written in doc/derivation.md."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array(((c, -s, 0, 0), (s, c, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1.0)))


# ---------------------------------------------------------------------------------------------
# Inverse kinematics, one target
# ---------------------------------------------------------------------------------------------

class IKSolution(NamedTuple):
    """One joint solution q (5,) [rad] and the branch it lies on."""

    q: np.ndarray
    branch: Branch


class IKResult(NamedTuple):
    """
    Outcome of :func:`ik`: every valid solution, best first, or a status saying why none.

    ``solutions`` is ordered by joint-space distance to the seed when one was given, else by
    :class:`Branch` (elbow up and facing the target first). ``message`` is empty on success.
    """

    status: IKStatus
    message: str
    solutions: tuple[IKSolution, ...] = ()

    @property
    def ok(self) -> bool:
        """Return True when at least one solution exists."""
        return self.status is IKStatus.OK

    @property
    def best(self) -> np.ndarray:
        """Return the preferred solution q (5,) [rad]; raises ValueError when there is none."""
        if not self.solutions:
            raise ValueError(f'no IK solution: {self.message}')
        return self.solutions[0].q


_BRANCH_PAIRS = ((Branch.FRONT_UP, Branch.FRONT_DOWN), (Branch.BACK_UP, Branch.BACK_DOWN))


def whole_turns_off(angle: float | np.ndarray) -> float | np.ndarray:
    """
    Return ``angle`` [rad] less its whole turns, in [-pi, pi], exactly (fmod is exact).

    One function for :func:`ik` and :func:`ik_batch`, so that both solve the same pitch and
    roll: a float gives a float, an array an array; inf and NaN give NaN.

    >>> whole_turns_off(-0.5) == -0.5 and whole_turns_off(7.0) == 7.0 - TWO_PI
    True
    """
    if isinstance(angle, float):
        if not math.isfinite(angle):
            return math.nan
        turned = math.fmod(angle, TWO_PI)
        return (turned - TWO_PI if turned > math.pi else turned + TWO_PI if turned < -math.pi
                else turned)
    with np.errstate(invalid='ignore'):
        turned = np.fmod(angle, TWO_PI)
        return np.where(turned > math.pi, turned - TWO_PI,
                        np.where(turned < -math.pi, turned + TWO_PI, turned))


def ik(target: Sequence[float], arm: ArmConfig, pitch: float = TOOL_DOWN_PITCH,
       roll: float = 0.0, seed: Optional[Sequence[float]] = None,
       all_branches: bool = True) -> IKResult:
    """
    Closed-form IK: joints that put the tool point at ``target`` (3,) [m] in base_link.

    ``pitch`` [rad] is the approach pitch q1 + q2 + q3 (pi/2: tool straight down) and ``roll``
    [rad] the wrist roll q4. Every branch (base facing / turned away x elbow up / down) that
    respects the joint limits is returned, nearest to ``seed`` (5,) [rad] first if given. With
    ``all_branches=False`` and no seed, the search stops at the first valid branch.
    Raises ValueError for a seed that is not 5 finite values.
    """
    if isinstance(target, np.ndarray):
        target = target.tolist()
    x, y, z = map(float, target)
    pitch, roll = float(pitch), float(roll)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)
            and math.isfinite(pitch) and math.isfinite(roll)):
        return IKResult(IKStatus.NOT_FINITE,
                        f'target ({x}, {y}, {z}), pitch {pitch} and roll {roll} must be finite')
    if seed is not None:
        seed = tuple(float(v) for v in seed)
        if len(seed) != 5 or not all(map(math.isfinite, seed)):
            raise ValueError(f'seed must be 5 finite joint values [rad], got {seed!r}')
    # Whole turns off first (exactly): a huge pitch would take the wrist angle's digits with it.
    pitch, roll = whole_turns_off(pitch), whole_turns_off(roll)
    side = 2.0 * arm.d1
    radius_sq = x * x + y * y
    if radius_sq < side * side * (1.0 - REACH_TOLERANCE):
        return IKResult(
            IKStatus.INSIDE_OFFSET_CYLINDER,
            f'target ({x:.6g}, {y:.6g}, {z:.6g}) m lies {math.sqrt(radius_sq):.6g} m from the '
            f'base axis, inside the {side:.6g} m (2*d1) offset cylinder the tool cannot enter')
    stop_at_first = not all_branches and seed is None
    l1, l2 = arm.l1, arm.l2
    reach, front_yaw, back_yaw = _arm_planes(x, y, arm)
    cp, sp = math.cos(pitch), math.sin(pitch)
    tool_forward = arm.l3 * cp + arm.d2 * sp
    drop = arm.l0 - z - arm.l3 * sp + arm.d2 * cp           # wrist depth below the shoulder
    found: list[tuple[float, ...]] = []
    branches: list[Branch] = []
    reachable = False
    # At reach 0 (target on the offset cylinder) the back branches repeat the front ones.
    facings = ((reach, front_yaw, _BRANCH_PAIRS[0]), (-reach, back_yaw, _BRANCH_PAIRS[1]))
    if abs(front_yaw - back_yaw) <= DUPLICATE_TOLERANCE:
        facings = facings[:1]
    four_l1_l2 = 4.0 * l1 * l2
    reach_slack = 0.5 * REACH_TOLERANCE * four_l1_l2   # |cos(elbow)| <= 1 + REACH_TOLERANCE
    for facing, q0, pair in facings:
        forward = facing - tool_forward                     # wrist distance along the plane
        # Elbow angle from the half-angle terms (accurate when folded or stretched, where the
        # law of cosines loses digits): 4 l1 l2 = stretch + fold, cos = (fold - stretch) / ...
        wrist_sq = forward * forward + drop * drop
        stretch = (l1 + l2) * (l1 + l2) - wrist_sq
        fold = wrist_sq - (l1 - l2) * (l1 - l2)
        if stretch < -reach_slack or fold < -reach_slack:
            continue
        reachable = True
        stretch, fold = max(stretch, 0.0), max(fold, 0.0)
        cos_elbow = (fold - stretch) / four_l1_l2
        sin_elbow = 2.0 * math.sqrt(stretch * fold) / four_l1_l2
        if forward < 0.0:                                   # elbow above the shoulder-wrist line
            sin_elbow = -sin_elbow
        line = math.atan2(drop, forward)
        shoulder_in = l1 + l2 * cos_elbow
        elbow = math.atan2(sin_elbow, cos_elbow)
        # A straight elbow has one solution, not an up and a down one.
        signs = ((1.0, pair[0]), (-1.0, pair[1])) if 2.0 * abs(elbow) > DUPLICATE_TOLERANCE else (
            (1.0, pair[0]),)
        for sign, branch in signs:
            q1 = line - math.atan2(sign * l2 * sin_elbow, shoulder_in)
            q = _into_limits((q0, q1, sign * elbow, pitch - q1 - sign * elbow, roll), arm)
            if q is None:
                continue
            found.append(q)
            branches.append(branch)
            if stop_at_first:
                break
        if stop_at_first and found:
            break
    if found:
        rows = np.array(found)
        solutions = list(map(IKSolution, rows, branches))
        if seed is not None:
            distances = np.sum((rows - np.array(seed)) ** 2, axis=1)
            solutions = [solutions[i] for i in np.argsort(distances, kind='stable')]
        return IKResult(IKStatus.OK, '', tuple(solutions))
    if reachable:
        return IKResult(IKStatus.JOINT_LIMITS,
                        f'target ({x:.6g}, {y:.6g}, {z:.6g}) m with pitch {pitch:.6g} rad is '
                        'reached only by configurations outside the joint limits')
    wrist = min(math.hypot(reach - tool_forward, drop), math.hypot(reach + tool_forward, drop))
    return IKResult(
        IKStatus.OUT_OF_REACH,
        f'target ({x:.6g}, {y:.6g}, {z:.6g}) m with pitch {pitch:.6g} rad is out of reach: the '
        f'wrist would have to be {wrist:.6g} m from the shoulder, the arm spans '
        f'{abs(l1 - l2):.6g} to {l1 + l2:.6g} m')


def _arm_planes(x: float, y: float, arm: ArmConfig) -> tuple[float, float, float]:
    """
    In-plane reach [m] of a target, and the base yaws [rad] that face it and turn away.

    The arm's plane runs 2*d1 beside the base axis, so ``y cos(q0) - x sin(q0) = 2 d1``: the
    target lies at +reach (front) or -reach (back) along the plane.
    """
    side = 2.0 * arm.d1
    rho = math.atan2(y, x)
    reach = math.sqrt(max(x * x + y * y - side * side, 0.0))
    offset = math.atan2(side, reach)   # asin(2 d1 / R)
    return reach, rho - offset, rho + offset - math.pi


class PoseIKResult(NamedTuple):
    """
    Outcome of :func:`ik_pose`: the IK result at the nearest reachable orientation.

    ``pitch`` and ``roll`` [rad] define the orientation actually reached,
    ``Rz(q0) Ry(pitch) Rx(roll)``; ``orientation_error`` [rad] is its angle to the request.
    ``reached_position`` (3,) [m] and ``reached_quaternion`` (x, y, z, w) are the tool pose of
    the best solution in base_link (None without a solution).
    """

    ik: IKResult
    pitch: float
    roll: float
    orientation_error: float
    reached_position: Optional[np.ndarray] = None
    reached_quaternion: Optional[np.ndarray] = None


def unit_quaternion(quaternion: Sequence[float]) -> np.ndarray:
    """
    Return ``quaternion`` (x, y, z, w) scaled to unit norm (any finite, nonzero scale).

    Scaled by its largest component first, so that a huge one does not overflow the norm.
    Raises ValueError for a non-finite or zero quaternion.
    """
    q = np.array([float(v) for v in quaternion])
    if q.shape != (4,) or not np.isfinite(q).all():
        raise ValueError(f'orientation {q.tolist()} is not a finite quaternion (x, y, z, w)')
    scale = float(np.max(np.abs(q)))
    if scale == 0.0:
        raise ValueError('orientation quaternion has zero norm')
    q /= scale
    return q / np.linalg.norm(q)


def ik_pose(target: Sequence[float], orientation: np.ndarray, arm: ArmConfig,
            seed: Optional[Sequence[float]] = None) -> PoseIKResult:
    """
    IK for a pose: the position ``target`` (3,) [m] exactly, the orientation projected.

    ``orientation`` is a rotation matrix (3, 3) or a quaternion (x, y, z, w) of any nonzero
    norm (normalised here, see :func:`unit_quaternion`).

    A 5-joint arm reaches at a position only the orientations ``Rz(q0) Ry(pitch) Rx(roll)``
    with q0 fixed by the position (front or back). For each base yaw, the requested tool axis
    (x column) projected into the arm's vertical plane gives the pitch (or, where the arm
    cannot take that pitch at this position, the nearest pitch it can take), and the roll is the
    one nearest the requested rotation about that axis. The base yaw with the smaller
    orientation error wins (ties: nearest the seed, else facing the target). Raises ValueError
    for a non-finite orientation or seed, or a zero quaternion.
    """
    result = ik_pose_candidates(target, orientation, arm, seed)[0]
    if not result.ik.ok:
        return result
    position, quaternion = fk_position_quaternion(result.ik.best, arm)
    return result._replace(reached_position=position, reached_quaternion=quaternion)


def ik_pose_candidates(target: Sequence[float], orientation: np.ndarray, arm: ArmConfig,
                       seed: Optional[Sequence[float]] = None) -> tuple[PoseIKResult, ...]:
    """
    Every answer :func:`ik_pose` could give: the base yaws that tie on the least error.

    Each candidate holds the branches of one facing (front or back) at its pitch and roll,
    best first (nearest the seed, else facing the target); ``ik_pose`` answers the first. A
    tool pointing straight down ties both facings (the base yaw turns into the roll). Without
    a solution, one candidate saying why. No reached pose (see :func:`ik_pose`). Raises
    ValueError as ik_pose does.
    """
    rotation = np.asarray(orientation, dtype=float)
    if rotation.shape == (4,):
        rotation = quaternion_to_matrix(unit_quaternion(rotation))
    if rotation.shape != (3, 3) or not np.isfinite(rotation).all():
        raise ValueError(f'rotation must be a finite (3, 3) matrix, got {rotation!r}')
    return _ik_pose(target, rotation, arm, seed)


def _ik_pose(target: Sequence[float], rotation: np.ndarray, arm: ArmConfig,
             seed: Optional[Sequence[float]]) -> tuple[PoseIKResult, ...]:
    """:func:`ik_pose_candidates` for a rotation matrix."""
    x, y, z = (float(v) for v in target)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return (PoseIKResult(ik(target, arm, seed=seed), math.nan, math.nan, math.nan),)
    reach, front_yaw, back_yaw = _arm_planes(x, y, arm)
    candidates = []
    for yaw, forward, facing in ((front_yaw, reach, (Branch.FRONT_UP, Branch.FRONT_DOWN)),
                                 (back_yaw, -reach, (Branch.BACK_UP, Branch.BACK_DOWN))):
        pitch = _reachable_pitch(_pitch_toward(yaw, rotation), forward, arm.l0 - z, arm)
        roll, error = _roll_and_error(yaw, pitch, rotation)
        result = ik(target, arm, pitch=pitch, roll=roll, seed=seed)
        solutions = tuple(s for s in result.solutions if s.branch in facing)
        if result.ok and not solutions:
            continue   # only the other facing reaches this pitch: judged with its own
        candidates.append(PoseIKResult(result._replace(solutions=solutions) if solutions
                                       else result, pitch, roll, error))
    solved = [c for c in candidates if c.ik.ok]
    if not solved:
        return (candidates[0] if candidates else PoseIKResult(
            ik(target, arm, seed=seed), math.nan, math.nan, math.nan),)
    least = min(c.orientation_error for c in solved)
    tied = [c for c in solved if c.orientation_error <= least + ORIENTATION_TIE_TOLERANCE]
    if seed is not None and len(tied) > 1:
        seed_array = np.array([float(v) for v in seed])
        tied.sort(key=lambda c: float(np.sum((c.ik.best - seed_array) ** 2)))
    return tuple(tied)


def _pitch_toward(yaw: float, rotation: np.ndarray) -> float:
    """Pitch [rad] of the requested tool axis (column 0) projected into the plane of ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    axis = rotation[:, 0]
    return math.atan2(-axis[2], c * axis[0] + s * axis[1])


def _reachable_pitch(pitch: float, forward: float, rise: float, arm: ArmConfig) -> float:
    """
    Return the pitch nearest ``pitch`` [rad] at which the wrist is within the arm's span.

    ``forward`` [m] is the target along the arm's plane, ``rise`` = l0 - z [m] its depth below
    the shoulder. The wrist lies on a circle of radius hypot(l3, d2) about the target, so its
    squared distance to the shoulder is ``A - 2 rho h cos(delta)``, delta the pitch's angle on
    that circle: the reachable pitches are |delta| in one interval. Returns ``pitch`` when it
    is reachable, or when no pitch is (ik() then says why).
    """
    rho = math.hypot(arm.l3, arm.d2)
    h = math.hypot(forward, rise)
    if rho * h == 0.0:
        return pitch
    offset = math.atan2(arm.d2, arm.l3) + math.atan2(rise, forward)
    spread = forward * forward + rise * rise + rho * rho
    cos_near = (spread - (arm.l1 - arm.l2) ** 2) / (2.0 * rho * h)   # wrist folded in
    cos_far = (spread - (arm.l1 + arm.l2) ** 2) / (2.0 * rho * h)    # wrist stretched out
    if cos_far > 1.0 or cos_near < -1.0:
        return pitch
    low, high = math.acos(min(1.0, cos_near)), math.acos(max(-1.0, cos_far))
    delta = math.remainder(pitch - offset, TWO_PI)
    nearest = math.copysign(min(max(abs(delta), low), high), delta)
    return pitch if nearest == delta else nearest + offset


def _roll_and_error(yaw: float, pitch: float, rotation: np.ndarray) -> tuple[float, float]:
    """Return the roll [rad] putting Rz(yaw) Ry(pitch) Rx(roll) nearest ``rotation``; the angle."""
    c, s = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    # M = Ry(pitch)^T Rz(yaw)^T rotation; the best roll maximises trace(Rx(roll)^T M).
    m = (np.array(((cp, 0.0, -sp), (0.0, 1.0, 0.0), (sp, 0.0, cp)))
         @ np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))) @ rotation)
    roll = math.atan2(m[2, 1] - m[1, 2], m[1, 1] + m[2, 2])
    cr, sr = math.cos(roll), math.sin(roll)
    residual = np.array(((1.0, 0.0, 0.0), (0.0, cr, sr), (0.0, -sr, cr))) @ m   # Rx(roll)^T M
    # Rotation angle of the residual, by atan2 (accurate near zero, unlike acos of the trace).
    sine = 0.5 * math.sqrt((residual[2, 1] - residual[1, 2]) ** 2
                           + (residual[0, 2] - residual[2, 0]) ** 2
                           + (residual[1, 0] - residual[0, 1]) ** 2)
    return roll, math.atan2(sine, 0.5 * (np.trace(residual) - 1.0))


def _into_limits(q: tuple[float, ...], arm: ArmConfig) -> Optional[tuple[float, ...]]:
    """Move each angle by whole turns into its limits (clamped within LIMIT_TOLERANCE), or None."""
    lo, hi = arm.lower, arm.upper
    if (lo[0] <= q[0] <= hi[0] and lo[1] <= q[1] <= hi[1] and lo[2] <= q[2] <= hi[2]
            and lo[3] <= q[3] <= hi[3] and lo[4] <= q[4] <= hi[4]):
        return q   # the common case, checked without a loop
    out = []
    for value, low, high in zip(q, lo, hi):
        if not low <= value <= high:
            value = (value + math.pi) % TWO_PI - math.pi
            for candidate in (value, value + TWO_PI, value - TWO_PI):
                if low - LIMIT_TOLERANCE <= candidate <= high + LIMIT_TOLERANCE:
                    value = min(high, max(low, candidate))
                    break
            else:
                return None
        out.append(value)
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# Inverse kinematics, batched
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class IKBatchResult:
    """
    Outcome of :func:`ik_batch` for N targets.

    ``solutions`` (N, 4, 5) [rad] holds one row per :class:`Branch`; ``valid`` (N, 4) says which
    rows are solutions (the others are NaN and never to be used); ``status`` (N,) holds
    :class:`IKStatus` codes (OK when any branch is valid). A degenerate branch that repeats an
    earlier one is marked invalid, as in :func:`ik`.
    """

    solutions: np.ndarray
    valid: np.ndarray
    status: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Success mask (N,)."""
        return self.status == IKStatus.OK

    def best(self) -> np.ndarray:
        """First valid branch per target (N, 5) [rad] in Branch order; NaN rows where none."""
        first = np.argmax(self.valid, axis=1)
        best = self.solutions[np.arange(len(first)), first]
        best[~self.ok] = np.nan
        return best


def ik_batch(targets: np.ndarray, arm: ArmConfig, pitch: float | np.ndarray = TOOL_DOWN_PITCH,
             roll: float | np.ndarray = 0.0) -> IKBatchResult:
    """Vectorised :func:`ik` for targets (N, 3) [m]; pitch and roll [rad] scalars or (N,)."""
    targets = _as_batch(targets, 3, 'targets')
    count = targets.shape[0]
    pitch = _scalar_or_rows(pitch, count, 'pitch')
    roll = _scalar_or_rows(roll, count, 'roll')
    pitch, roll = whole_turns_off(pitch), whole_turns_off(roll)    # as ik() does
    solutions = np.empty((count, BRANCH_COUNT, 5))
    valid = np.empty((count, BRANCH_COUNT), dtype=bool)
    status = np.empty(count, dtype=np.int8)

    def solve(rows: slice) -> None:
        _ik_rows(targets[rows], _rows(pitch, rows), _rows(roll, rows), arm,
                 solutions[rows], valid[rows], status[rows])

    _run_in_chunks(solve, count)
    return IKBatchResult(solutions, valid, status)


def _ik_rows(targets: np.ndarray, pitch: float | np.ndarray, roll: float | np.ndarray,
             arm: ArmConfig, solutions: np.ndarray, valid: np.ndarray, status: np.ndarray) -> None:
    """Solve one chunk of :func:`ik_batch`, writing into the given output views."""
    l1, l2 = arm.l1, arm.l2
    side = 2.0 * arm.d1
    x, y, z = targets[:, 0], targets[:, 1], targets[:, 2]
    with np.errstate(invalid='ignore', divide='ignore'):
        finite = np.isfinite(targets).all(axis=1) & np.isfinite(pitch) & np.isfinite(roll)
        radius_sq = x * x + y * y
        outside_cylinder = radius_sq >= side * side * (1.0 - REACH_TOLERANCE)
        usable = finite & outside_cylinder
        rho = np.arctan2(y, x)
        reach = np.sqrt(np.maximum(radius_sq - side * side, 0.0))
        offset = np.arctan2(side, reach)
        cp, sp = np.cos(pitch), np.sin(pitch)
        tool_forward = arm.l3 * cp + arm.d2 * sp
        drop = arm.l0 - z - arm.l3 * sp + arm.d2 * cp
        geometric = np.empty_like(valid)
        four_l1_l2 = 4.0 * l1 * l2
        reach_slack = 0.5 * REACH_TOLERANCE * four_l1_l2
        for index, (facing, q0) in enumerate(((reach, rho - offset),
                                              (-reach, rho + offset - np.pi))):
            forward = facing - tool_forward
            wrist_sq = forward * forward + drop * drop   # half-angle terms, as in ik()
            stretch = (l1 + l2) * (l1 + l2) - wrist_sq
            fold = wrist_sq - (l1 - l2) * (l1 - l2)
            inside = usable & (stretch >= -reach_slack) & (fold >= -reach_slack)
            np.maximum(stretch, 0.0, out=stretch)
            np.maximum(fold, 0.0, out=fold)
            cos_elbow = (fold - stretch) / four_l1_l2
            sin_elbow = np.sqrt(stretch * fold) * (2.0 / four_l1_l2)
            np.negative(sin_elbow, out=sin_elbow, where=forward < 0.0)
            elbow = np.arctan2(sin_elbow, cos_elbow)
            line = np.arctan2(drop, forward)
            shoulder_in = l1 + l2 * cos_elbow
            # Degenerate branches repeat an earlier one: a straight elbow, or reach 0.
            distinct = np.abs(elbow) * 2.0 > DUPLICATE_TOLERANCE
            if index == 1:
                inside &= np.pi - 2.0 * offset > DUPLICATE_TOLERANCE
            for column, sign in ((2 * index, 1.0), (2 * index + 1, -1.0)):
                q1 = line - np.arctan2(sign * l2 * sin_elbow, shoulder_in)
                branch = solutions[:, column]
                branch[:, 0] = q0
                branch[:, 1] = q1
                branch[:, 2] = sign * elbow
                branch[:, 3] = pitch - q1 - sign * elbow
                branch[:, 4] = roll
                geometric[:, column] = inside if sign > 0 else inside & distinct
        in_limits = _into_limits_batch(solutions, arm)
        np.logical_and(geometric, in_limits, out=valid)
    solutions[~valid] = np.nan
    status[:] = IKStatus.OUT_OF_REACH
    status[geometric.any(axis=1)] = IKStatus.JOINT_LIMITS
    status[valid.any(axis=1)] = IKStatus.OK
    status[~outside_cylinder] = IKStatus.INSIDE_OFFSET_CYLINDER
    status[~finite] = IKStatus.NOT_FINITE


def _into_limits_batch(q: np.ndarray, arm: ArmConfig) -> np.ndarray:
    """Vectorised :func:`_into_limits` on q (..., 5), in place; returns the in-limits mask."""
    fits = np.ones(q.shape[:-1], dtype=bool)
    for joint, (lo, hi) in enumerate(zip(arm.lower, arm.upper)):
        column = q[..., joint]
        outside = (column < lo) | (column > hi)
        if not outside.any():
            continue
        wrapped = (column[outside] + np.pi) % TWO_PI - np.pi
        moved = np.full_like(wrapped, np.nan)
        for shift in (0.0, TWO_PI, -TWO_PI):
            candidate = wrapped + shift
            take = np.isnan(moved) & (candidate >= lo - LIMIT_TOLERANCE) & (
                candidate <= hi + LIMIT_TOLERANCE)
            moved[take] = np.clip(candidate[take], lo, hi)
        column[outside] = moved
        fits[outside] &= ~np.isnan(moved)
    return fits


# Rows per chunk of batched work: small enough to stay in cache, large enough that numpy's
# per-call overhead is negligible. Chunks run on a thread pool (numpy releases the GIL).
CHUNK_ROWS = 8192
_POOL: Optional[concurrent.futures.ThreadPoolExecutor] = None


def _run_in_chunks(work: Callable[[slice], None], count: int) -> None:
    """Call ``work(rows)`` over consecutive row slices covering ``range(count)``, in parallel."""
    global _POOL
    chunks = [slice(start, min(start + CHUNK_ROWS, count))
              for start in range(0, count, CHUNK_ROWS)]
    if len(chunks) <= 1:
        for rows in chunks:
            work(rows)
        return
    if _POOL is None:
        _POOL = concurrent.futures.ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                                                      thread_name_prefix='arm_kinematics')
    for future in [_POOL.submit(work, rows) for rows in chunks]:
        future.result()


def _scalar_or_rows(value: float | np.ndarray, count: int, what: str) -> float | np.ndarray:
    """Return a float, or an (N,) float array checked against the batch size."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return float(array)
    if array.shape != (count,):
        raise ValueError(f'{what} must be a scalar or shape ({count},), got {array.shape}')
    return array


def _rows(value: float | np.ndarray, rows: slice) -> float | np.ndarray:
    return value[rows] if isinstance(value, np.ndarray) else value


def _as_batch(values: np.ndarray, width: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != width:
        raise ValueError(f'{what} must have shape (N, {width}), got {values.shape}')
    return values
