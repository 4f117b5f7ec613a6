"""
Self-collision and collision with the surroundings, on Pinocchio's geometry model with coal.

The bodies are those of :mod:`arm_kinematics.core.collision_geometry`: a coal capsule per link
of the arm (a sphere where the segment has no length), the ground as a half space (coal's
``Halfspace``: the solid side is below ``ground_z``), and the configured boxes. Every pair of
bodies is checked except the configured ``disabled_pairs`` and pairs of two fixed bodies (the
ground, the boxes and base_link do not move against each other).

Distances are signed [m]: the gap between two bodies, negative when they overlap (coal's
penetration depth). A configuration collides when some checked pair's distance is below 0.

:func:`ik_collision_free` is the layer above :func:`~arm_kinematics.core.kinematics.ik`: that
keeps returning every branch; this one drops the colliding branches and, when none is left,
refuses with :attr:`~arm_kinematics.motion.status.MotionStatus.COLLISION`, naming a pair.
:func:`ik_pose_collision_free` is the same layer above
:func:`~arm_kinematics.core.kinematics.ik_pose`; both split branches with :func:`free_branches`.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple, Optional, Sequence

from arm_kinematics.core.collision_geometry import (
    arm_capsules, CollisionConfig, GROUND, nominal_collision)
from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.inertials import nominal_inertials
from arm_kinematics.core.kinematics import (
    fk_position_quaternion, ik, ik_pose_candidates, IKResult, IKSolution, TOOL_DOWN_PITCH)
from arm_kinematics.core.urdf import joint_origins
from arm_kinematics.dynamics.rigid_body import build_model
from arm_kinematics.motion.status import from_ik, MotionStatus
import numpy as np
import pinocchio as pin
# coal (formerly hpp-fcl) comes with Pinocchio, which names it: no dependency of its own.
from pinocchio import coal


class Contact(NamedTuple):
    """The closest pair of bodies at a configuration: their names and signed distance [m]."""

    first: str
    second: str
    distance: float

    @property
    def colliding(self) -> bool:
        """Return True when the bodies overlap (distance < 0)."""
        return self.distance < 0.0

    def describe(self) -> str:
        """Return 'a and b' with the gap or overlap in mm, for messages."""
        what = 'overlap by' if self.colliding else 'are'
        apart = '' if self.colliding else ' apart'
        return (f'{self.first} and {self.second} {what} {abs(self.distance) * 1e3:.1f} mm'
                f'{apart}')


def _segment_placement(start: Sequence[float], end: Sequence[float]) -> pin.SE3:
    """Return the frame at the segment's middle, its z axis along it (coal's capsule axis)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    rotation = np.eye(3)
    if length > 0.0:
        z = axis / length
        helper = np.array((1.0, 0.0, 0.0)) if abs(z[0]) < 0.9 else np.array((0.0, 1.0, 0.0))
        x = np.cross(helper, z)
        x /= np.linalg.norm(x)
        rotation = np.column_stack((x, np.cross(z, x), z))
    return pin.SE3(rotation, 0.5 * (start + end))


class CollisionModel:
    """
    The arm's collision bodies on a Pinocchio geometry model; one data reused by every call.

    ``pairs`` are the checked (first, second) body names, in the geometry model's order.
    Joint vectors q are (5,) [rad] in the arm's joint order.
    """

    def __init__(self, arm: ArmConfig, collision: Optional[CollisionConfig] = None) -> None:
        collision = collision or nominal_collision()
        collision.check_names(arm)
        self.arm, self.config = arm, collision
        self.model = build_model(arm, nominal_inertials().replace(joint_names=arm.joint_names))
        self.data = self.model.createData()
        self.geometry = pin.GeometryModel()
        moving = {}
        for capsule in arm_capsules(arm, collision):
            joint = 0 if capsule.joint is None else capsule.joint + 1
            shape = (coal.Capsule(capsule.radius, capsule.length) if capsule.length > 0.0
                     else coal.Sphere(capsule.radius))
            self.geometry.addGeometryObject(pin.GeometryObject(
                capsule.name, joint, _segment_placement(capsule.start, capsule.end), shape))
            moving[capsule.name] = joint != 0
        self.geometry.addGeometryObject(pin.GeometryObject(
            GROUND, 0, pin.SE3.Identity(),
            coal.Halfspace(np.array((0.0, 0.0, 1.0)), collision.ground_z)))
        moving[GROUND] = False
        for box in collision.boxes:
            c, s = np.cos(box.yaw), np.sin(box.yaw)
            rotation = np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
            self.geometry.addGeometryObject(pin.GeometryObject(
                box.name, 0, pin.SE3(rotation, np.array(box.center)), coal.Box(*box.size)))
            moving[box.name] = False
        disabled = set(collision.disabled_pairs)
        names = [g.name for g in self.geometry.geometryObjects]
        self.pairs: list[tuple[str, str]] = []
        for i, j in itertools.combinations(range(len(names)), 2):
            pair = tuple(sorted((names[i], names[j])))
            if pair in disabled or not (moving[names[i]] or moving[names[j]]):
                continue
            self.geometry.addCollisionPair(pin.CollisionPair(i, j))
            self.pairs.append((names[i], names[j]))
        self.geometry_data = pin.GeometryData(self.geometry)
        # How far (5,) [m] any point of the arm can be from each joint's axis: a bound on the
        # motion of every body point, |dp| <= sum_i sweep_radii[i] |dq_i|.
        lengths = [math.hypot(*xyz) for xyz, _ in joint_origins(arm)[1:]] + [0.0]
        padding = max(collision.base_radius, *collision.link_radius)
        self.sweep_radii = np.array([sum(lengths[i:]) + padding for i in range(len(lengths))])

    def distances(self, q: Sequence[float]) -> np.ndarray:
        """Return the signed distance of every checked pair (len(pairs),) [m] at q."""
        pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data,
                             np.asarray(q, dtype=float))
        return np.array([r.min_distance for r in self.geometry_data.distanceResults])

    def closest(self, q: Sequence[float]) -> Contact:
        """Return the checked pair nearest to touching (the most overlapping one) at q."""
        index = pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data,
                                     np.asarray(q, dtype=float))
        return Contact(*self.pairs[index],
                       float(self.geometry_data.distanceResults[index].min_distance))

    def collides(self, q: Sequence[float]) -> Optional[Contact]:
        """Return the most overlapping pair at q, or None when q is free."""
        contact = self.closest(q)
        return contact if contact.colliding else None


class FreeIKResult(NamedTuple):
    """
    :func:`ik_collision_free`'s answer: the free branches, best first, or why there is none.

    ``refused`` holds each colliding branch with the pair that collides there.
    """

    status: MotionStatus
    message: str
    solutions: tuple[IKSolution, ...] = ()
    refused: tuple[tuple[IKSolution, Contact], ...] = ()

    @property
    def ok(self) -> bool:
        """Return True when a collision-free solution exists."""
        return self.status is MotionStatus.OK

    @property
    def best(self) -> np.ndarray:
        """Return the preferred free solution q (5,) [rad]; ValueError when there is none."""
        if not self.solutions:
            raise ValueError(f'no collision-free IK solution: {self.message}')
        return self.solutions[0].q


def ik_collision_free(target: Sequence[float], model: CollisionModel,
                      pitch: float = TOOL_DOWN_PITCH, roll: float = 0.0,
                      seed: Optional[Sequence[float]] = None,
                      all_branches: bool = True) -> FreeIKResult:
    """
    :func:`~arm_kinematics.core.kinematics.ik` without the branches that collide.

    The free branches keep ik's order (nearest the seed first, if given). When every branch
    collides the status is COLLISION and the message names the first branch's pair. With
    ``all_branches=False`` the checks stop at the first free branch, the only one answered.
    """
    answer: IKResult = ik(target, model.arm, pitch, roll, seed)
    if not answer.ok:
        return FreeIKResult(from_ik(answer.status), answer.message)
    return free_branches(answer.solutions, model, all_branches)


def free_branches(solutions: Sequence[IKSolution], model: CollisionModel,
                  all_branches: bool = True) -> FreeIKResult:
    """
    Split IK solutions (at least one, best first) into the free ones and the colliding ones.

    OK with the free ones in their order, or COLLISION naming the pair of the first. With
    ``all_branches=False``, stop at the first free one (``refused``: those before it).
    """
    free, refused = [], []
    for solution in solutions:
        contact = model.collides(solution.q)
        if contact is None:
            free.append(solution)
            if not all_branches:
                break
        else:
            refused.append((solution, contact))
    if free:
        return FreeIKResult(MotionStatus.OK, '', tuple(free), tuple(refused))
    solution, contact = refused[0]
    return FreeIKResult(
        MotionStatus.COLLISION,
        f'every IK solution collides: {solution.branch.name} has {contact.describe()}'
        + ''.join(f'; {s.branch.name}: {c.first} and {c.second}' for s, c in refused[1:]),
        (), tuple(refused))


class FreePoseIKResult(NamedTuple):
    """
    :func:`ik_pose_collision_free`'s answer: ``ik`` as ik_collision_free's, and the pose.

    ``pitch``, ``roll`` [rad] and ``orientation_error`` [rad] are those of the orientation
    reached (as :class:`~arm_kinematics.core.kinematics.PoseIKResult`'s); the reached position
    (3,) [m] and quaternion (x, y, z, w) are those of the best free solution (None without).
    """

    ik: FreeIKResult
    pitch: float
    roll: float
    orientation_error: float
    reached_position: Optional[np.ndarray] = None
    reached_quaternion: Optional[np.ndarray] = None


def ik_pose_collision_free(target: Sequence[float], orientation: np.ndarray,
                           model: CollisionModel,
                           seed: Optional[Sequence[float]] = None) -> FreePoseIKResult:
    """
    :func:`~arm_kinematics.core.kinematics.ik_pose` without the branches that collide.

    The orientation stays the nearest the arm reaches (ik_pose's); among the solutions there
    (both elbows, and both facings where they tie, as for a tool pointing straight down) the
    free ones are kept, nearest the seed first if given, else in ik_pose's order. When every
    one collides: COLLISION naming the pairs (a farther orientation is not tried). Raises
    ValueError as ik_pose does.
    """
    candidates = ik_pose_candidates(target, orientation, model.arm, seed)
    if not candidates[0].ik.ok:
        first = candidates[0]
        return FreePoseIKResult(FreeIKResult(from_ik(first.ik.status), first.ik.message),
                                first.pitch, first.roll, first.orientation_error)
    # Which candidate (orientation) each solution belongs to (by identity: q is an array).
    owners = {id(s): c for c in candidates for s in c.ik.solutions}
    answer = free_branches([s for c in candidates for s in c.ik.solutions], model)
    if not answer.ok:
        first = candidates[0]
        return FreePoseIKResult(answer, first.pitch, first.roll, first.orientation_error)
    free = [(owners[id(s)], s) for s in answer.solutions]
    if seed is not None and len(candidates) > 1:
        seed_array = np.asarray(seed, dtype=float)
        free.sort(key=lambda pair: float(np.sum((pair[1].q - seed_array) ** 2)))
    owner = free[0][0]
    position, quaternion = fk_position_quaternion(free[0][1].q, model.arm)
    return FreePoseIKResult(answer._replace(solutions=tuple(s for _, s in free)), owner.pitch,
                            owner.roll, owner.orientation_error, position, quaternion)
