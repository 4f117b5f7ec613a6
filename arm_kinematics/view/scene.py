"""
The arm's scene for the browser view, from its URDF (plain Python and numpy: no ROS, no viser).

:class:`ArmScene` reads the URDF's kinematic chain and its links' visual shapes (box, cylinder,
sphere; mesh files are listed as not drawn) and gives every link's pose in the root frame for a
joint configuration. It reads the XML with the standard library: yourdfpy (which the tests use
as an independent reader) brings trimesh and SciPy, 0.8 s to import and more at exit, and the
view must stop within a second. :data:`DEFAULT_CAMERA` is the page's fixed camera, framing the
whole workspace; :func:`project` maps points in the root frame to page pixels as that camera
sees them (three.js' perspective camera: vertical field of view, y up on the screen), which is
how the browser tests know where the arm must appear.

:func:`planned_path` is the tool's path of a joint trajectory, which the page draws: what
motion_node publishes on ``joint_trajectory_controller/joint_trajectory`` (or anyone else: the
CLI, a hand-built trajectory) is the motion the arm is about to make. Its path is the forward
kinematics of the points, from the measured joints when it arrived, as a
joint_trajectory_controller starts from where the arm is. Where consecutive points are far
apart (a one-point trajectory, a sparse hand-built one) it is filled in by joint-space
interpolation, so that no joint steps more than ``PATH_STEP_RAD`` between drawn points (the
controller interpolates in joint space too, so the tool's path between them is a curve).
Its times are on the clock of the joint states (a stamp of zero: "start now", at the latest
joint state's time); its joint vectors in the arm's order.

Poses are (4, 4) homogeneous matrices ``T_root_link``; positions [m]; angles [rad].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence
import xml.etree.ElementTree as ElementTree

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.joint_state import JointStateError, select_positions
from arm_kinematics.core.kinematics import fk_base_to_tool_batch
import numpy as np

# Joint types that move, and how.
_ROTATING = ('revolute', 'continuous')
_SLIDING = ('prismatic',)


class SceneError(ValueError):
    """The URDF cannot be drawn; the message names the problem."""


@dataclasses.dataclass(frozen=True)
class Shape:
    """One visual of a link: ``kind`` box (size: x, y, z), cylinder (radius, length), sphere."""

    link: str
    kind: str
    size: tuple[float, ...]
    T_link_shape: np.ndarray


@dataclasses.dataclass(frozen=True)
class ChainJoint:
    """One URDF joint: parent and child links, its origin in the parent, axis and type."""

    name: str
    kind: str
    parent: str
    child: str
    T_parent_joint: np.ndarray
    axis: np.ndarray

    @property
    def moves(self) -> bool:
        """Return True for a joint that takes a position (revolute, continuous, prismatic)."""
        return self.kind in _ROTATING + _SLIDING

    def T_parent_child(self, position: float) -> np.ndarray:
        """Pose (4, 4) of the child link in the parent link at ``position`` [rad or m]."""
        motion = np.eye(4)
        if self.kind in _ROTATING:
            motion[:3, :3] = axis_angle_matrix(self.axis, position)
        elif self.kind in _SLIDING:
            motion[:3, 3] = self.axis * position
        return self.T_parent_joint @ motion


class ArmScene:
    """
    A URDF's chain and shapes; :meth:`link_poses` poses every link for a configuration.

    ``joint_names`` are the moving joints in chain order (the order :meth:`link_poses` takes).
    ``skipped`` names visuals that are not drawn (meshes), one line each.
    """

    def __init__(self, root: str, joints: Sequence[ChainJoint], shapes: Sequence[Shape],
                 skipped: Sequence[str] = ()) -> None:
        self.root = root
        self.joints = tuple(joints)
        self.shapes = tuple(shapes)
        self.skipped = tuple(skipped)
        self.joint_names = tuple(j.name for j in self.joints if j.moves)
        self.links = (root, *(j.child for j in self.joints))

    @classmethod
    def from_urdf(cls, text: str) -> 'ArmScene':
        """Read URDF text; SceneError names what is wrong (not XML, no chain, a loop)."""
        try:
            robot = ElementTree.fromstring(text)
        except ElementTree.ParseError as error:
            raise SceneError(f'not a URDF: {error}') from None
        if robot.tag != 'robot':
            raise SceneError(f'not a URDF: the root element is <{robot.tag}>, not <robot>')
        links = [link.get('name', '') for link in robot.findall('link')]
        if not links:
            raise SceneError('the URDF has no links')
        joints = [_joint(element) for element in robot.findall('joint')]
        children = {j.child for j in joints}
        roots = [name for name in links if name not in children]
        if len(roots) != 1:
            raise SceneError(f'the URDF needs exactly one root link, found {roots or "none"}')
        by_parent: dict[str, list] = {}
        for joint in joints:
            by_parent.setdefault(joint.parent, []).append(joint)
        ordered, frontier = [], [roots[0]]
        while frontier:                      # breadth first: parents before children
            for joint in by_parent.get(frontier.pop(0), []):
                ordered.append(joint)
                frontier.append(joint.child)
        if len(ordered) != len(joints) or not children <= set(links):
            raise SceneError('the URDF joints do not form a tree of its links from its root')
        shapes, skipped = [], []
        for link in robot.findall('link'):
            for visual in link.findall('visual'):
                shape = _shape(link.get('name', ''), visual)
                if shape is None:
                    skipped.append(f'{link.get("name")}: a mesh or empty visual (not drawn)')
                else:
                    shapes.append(shape)
        return cls(roots[0], ordered, shapes, skipped)

    def link_poses(self, q: Sequence[float]) -> dict[str, np.ndarray]:
        """Pose T_root_link (4, 4) of every link, ``q`` in ``joint_names`` order [rad or m]."""
        if len(q) != len(self.joint_names):
            raise ValueError(f'{len(q)} joint values for {len(self.joint_names)} joints')
        positions = dict(zip(self.joint_names, (float(v) for v in q)))
        poses = {self.root: np.eye(4)}
        for joint in self.joints:
            poses[joint.child] = poses[joint.parent] @ joint.T_parent_child(
                positions.get(joint.name, 0.0))
        return poses

    def shape_centres(self, q: Sequence[float]) -> np.ndarray:
        """Centre (N, 3) of every shape in the root frame [m], in ``shapes`` order."""
        poses = self.link_poses(q)
        return np.array([(poses[s.link] @ s.T_link_shape)[:3, 3] for s in self.shapes])


def _numbers(element: Optional[ElementTree.Element], attribute: str, count: int,
             default: Sequence[float]) -> tuple[float, ...]:
    """``count`` numbers from an attribute; SceneError when they are not."""
    text = None if element is None else element.get(attribute)
    if text is None:
        if not default:
            raise SceneError(f'<{element.tag}> needs its {attribute}')
        return tuple(float(v) for v in default)
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != count or not all(map(math.isfinite, values)):
        raise SceneError(f'<{element.tag} {attribute}="{text}">: needs {count} finite numbers')
    return values


def _origin(element: Optional[ElementTree.Element]) -> np.ndarray:
    """Pose (4, 4) of an ``<origin xyz rpy>`` (rpy: roll about x, then pitch, then yaw)."""
    xyz = _numbers(element, 'xyz', 3, (0.0, 0.0, 0.0))
    roll, pitch, yaw = _numbers(element, 'rpy', 3, (0.0, 0.0, 0.0))
    pose = np.eye(4)
    pose[:3, :3] = (axis_angle_matrix((0, 0, 1), yaw) @ axis_angle_matrix((0, 1, 0), pitch)
                    @ axis_angle_matrix((1, 0, 0), roll))
    pose[:3, 3] = xyz
    return pose


def _joint(element: ElementTree.Element) -> ChainJoint:
    name, kind = element.get('name', ''), element.get('type', '')
    parent, child = element.find('parent'), element.find('child')
    if parent is None or child is None:
        raise SceneError(f'joint {name!r} needs a parent and a child link')
    axis = np.array(_numbers(element.find('axis'), 'xyz', 3, (1.0, 0.0, 0.0)))
    norm = float(np.linalg.norm(axis))
    if kind in _ROTATING + _SLIDING and not norm > 0.0:
        raise SceneError(f'joint {name!r} has a zero axis')
    return ChainJoint(name, kind, parent.get('link', ''), child.get('link', ''),
                      _origin(element.find('origin')), axis / (norm or 1.0))


def _shape(link: str, visual: ElementTree.Element) -> Optional[Shape]:
    origin = _origin(visual.find('origin'))
    geometry = visual.find('geometry')
    if geometry is None:
        return None
    box, cylinder, sphere = (geometry.find(kind) for kind in ('box', 'cylinder', 'sphere'))
    if box is not None:
        return Shape(link, 'box', _numbers(box, 'size', 3, ()), origin)
    if cylinder is not None:
        return Shape(link, 'cylinder', _numbers(cylinder, 'radius', 1, ()) +
                     _numbers(cylinder, 'length', 1, ()), origin)
    if sphere is not None:
        return Shape(link, 'sphere', _numbers(sphere, 'radius', 1, ()), origin)
    return None


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    x, y, z = (float(v) for v in axis)
    k = np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def matrix_to_wxyz(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Return the unit quaternion (w, x, y, z), viser's order, of a rotation matrix (3, 3)."""
    m = np.asarray(rotation, float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, \
            (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, \
            (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, \
            (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, \
            (m[1, 2] + m[2, 1]) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / norm, x / norm, y / norm, z / norm)


# --- the camera -------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Camera:
    """A perspective camera: position and look-at point [m], up direction, vertical fov [rad]."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov_y: float
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the unit vectors (right, up, forward) of the view in the root frame."""
        forward = np.subtract(self.look_at, self.position).astype(float)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward


# The page's camera: from the front right (azimuth -55 deg, elevation 28 deg), 1.45 m from a
# point beside the shoulder, so that the whole reach (a sphere of l1 + l2 + l3 + 2 d1 = 0.52 m
# about the shoulder) is in view on a 1200 x 800 page, left of the panel of controls that
# floats over the right side.
DEFAULT_CAMERA = Camera(position=(0.88, -0.95, 0.78), look_at=(0.15, 0.10, 0.10),
                        fov_y=math.radians(45.0))


def project(camera: Camera, points: np.ndarray, width: float,
            height: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Page pixels (N, 2) (x right, y down, from the canvas' top left) and depths (N,) [m].

    ``points`` (N, 3) in the root frame; ``width`` x ``height`` is the canvas [px]. A point
    behind the camera has depth <= 0 (its pixel means nothing).
    """
    right, up, forward = camera.basis()
    d = np.atleast_2d(np.asarray(points, float)) - np.asarray(camera.position, float)
    x, y, depth = d @ right, d @ up, d @ forward
    half_height = math.tan(0.5 * camera.fov_y)
    with np.errstate(divide='ignore', invalid='ignore'):
        ndc_x = x / (depth * half_height * (width / height))
        ndc_y = y / (depth * half_height)
    pixels = np.stack(((ndc_x + 1.0) * 0.5 * width, (1.0 - ndc_y) * 0.5 * height), axis=1)
    return pixels, depth


# --- the planned path -------------------------------------------------------------------------

# The largest joint step [rad] between two drawn points of a path (filled in where wider).
PATH_STEP_RAD = 0.01
# At most this many drawn points per path (a longer one is thinned evenly) [points].
PATH_POINTS_MAX = 2000


class PathError(ValueError):
    """A trajectory whose path cannot be drawn; the message names the problem."""


@dataclasses.dataclass(frozen=True)
class PlannedPath:
    """
    A trajectory's tool path: ``points`` (N, 3) [m], from ``start`` to ``end`` [s].

    ``start`` and ``end`` are on the joint states' clock; ``length`` is the path's [m].
    """

    points: np.ndarray
    start: float
    end: float

    @property
    def length(self) -> float:
        """Return the length of the tool's path [m]."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def segments(self) -> np.ndarray:
        """Return the path as (N - 1, 2, 3) line segments [m] (one of zero length if N is 1)."""
        points = self.points if len(self.points) > 1 else np.repeat(self.points, 2, axis=0)
        return np.stack((points[:-1], points[1:]), axis=1)

    def progress(self, now: float) -> float:
        """Return the share of the trajectory's time done at ``now`` [s], 0..1."""
        if self.end <= self.start:
            return 1.0 if now >= self.end else 0.0
        return min(1.0, max(0.0, (now - self.start) / (self.end - self.start)))

    def describe(self, now: float) -> str:
        """One line for the page: planned (starting in how long), moving (how far) or done."""
        what = f'{self.length:.3f} m in {self.end - self.start:.2f} s'
        if now < self.start:
            return f'planned path: {what}, starts in {self.start - now:.2f} s'
        if now < self.end:
            return f'planned path: {what}, {self.progress(now):.0%} done'
        return f'planned path: {what}, done'


def planned_path(arm: ArmConfig, joint_names: Sequence[str], stamp: float,
                 times: Sequence[float], positions: Sequence[Sequence[float]],
                 q_now: Optional[Sequence[float]], now: float) -> PlannedPath:
    """
    Return the tool path of a trajectory that came when the arm was at ``q_now`` at ``now``.

    ``q_now`` None (no joint state yet): the path starts at the first point.

    ``joint_names`` name the columns of ``positions`` (one row per point, any joint order;
    joints of other arms are ignored), ``times`` (N,) are the points' time_from_start [s],
    ``stamp`` the trajectory's start [s] (0: ``now``). PathError names what is wrong: no
    points, a missing joint, rows of the wrong length, numbers that are not finite, times that
    go back.
    """
    if not len(positions):
        raise PathError('the trajectory has no points')
    if len(times) != len(positions):
        raise PathError(f'{len(times)} times for {len(positions)} points')
    rows = []
    for index, row in enumerate(positions):
        try:
            rows.append(select_positions(joint_names, row, arm.joint_names))
        except JointStateError as error:
            raise PathError(f'point {index}: {error}') from None
    q = np.vstack(([] if q_now is None else [np.asarray(q_now, float)]) + rows)
    t = np.asarray(times, float)
    if not (np.isfinite(q).all() and np.isfinite(t).all() and math.isfinite(stamp)):
        raise PathError('its positions and times must be finite numbers')
    if (np.diff(t) < 0.0).any() or t[0] < 0.0:
        raise PathError('its times from start must be >= 0 and must not go back')
    start = now if stamp == 0.0 else float(stamp)
    return PlannedPath(fk_base_to_tool_batch(_filled_in(q), arm)[:, :3, 3], start,
                       start + float(t[-1]))


def _filled_in(q: np.ndarray) -> np.ndarray:
    """Joint rows (M, J) with rows between wide steps, at most PATH_STEP_RAD apart."""
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    pieces = [q[:1]]
    for row, (a, b) in enumerate(zip(q[:-1], q[1:])):
        count = max(1, math.ceil(steps[row] / PATH_STEP_RAD))
        fractions = np.arange(1, count + 1)[:, None] / count
        pieces.append(a + fractions * (b - a))
    filled = np.vstack(pieces)
    if len(filled) > PATH_POINTS_MAX:
        filled = filled[np.linspace(0, len(filled) - 1, PATH_POINTS_MAX).round().astype(int)]
    return filled
