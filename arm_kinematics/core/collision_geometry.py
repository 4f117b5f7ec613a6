"""
The arm's collision bodies and its surroundings, from the configuration (plain Python, no ROS).

Each body of the arm is a capsule: the segment from its link's origin to the next joint's
origin (the tool point for the wrist), as the URDF's visual boxes are drawn, swept by a sphere
of the configured radius. The base column (``base_link``) runs from the base plate (z = 0) up
to the shoulder axis (z = l0). A link with radius 0 has no shape (the base yaw link, whose
next joint sits on its own origin, and the tool flange by default).

The surroundings: the ground, a half space below ``environment.ground_z`` [m] in base_link
(default 0, the base plate's plane), and optional boxes, each named in ``environment.boxes``
with its ``environment.<name>.center`` (3,) [m] in base_link, ``size`` (3,) [m] (full edge
lengths along the box's axes) and ``yaw`` [rad] about z (default 0). Boxes usually come from a
parameter file of their own (a table, a wall), read over the arm's file.

Pairs that touch in every configuration are never checked, as in an SRDF's
``disable_collisions``: ``collision.disabled_pairs`` lists them as ``'body body'`` strings.

Parameters (``config/arm.yaml``): ``collision.base_radius`` [m], ``collision.link_radius``
(5,) [m] in joint order, ``collision.disabled_pairs``, ``environment.ground_z`` [m],
``environment.boxes`` (names, optional).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
from typing import Any, Mapping, NamedTuple, Optional

from arm_kinematics.core.config import (
    ArmConfig, ConfigError, default_config_path, is_real_number, JOINT_COUNT,
    load_parameter_file)
from arm_kinematics.core.inertials import link_name
from arm_kinematics.core.names import BASE_FRAME

GROUND = 'ground'


class Capsule(NamedTuple):
    """
    One body of the arm: the segment start-end [m] in its link's frame, swept by ``radius`` [m].

    ``joint`` is the index of the joint that turns the link (``None``: base_link, fixed).
    """

    name: str
    joint: Optional[int]
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius: float

    @property
    def length(self) -> float:
        """Return the segment's length [m] (0: a sphere)."""
        return math.dist(self.start, self.end)


class Box(NamedTuple):
    """An obstacle: centre (3,) [m] in base_link, full size (3,) [m], yaw about z [rad]."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0


@dataclasses.dataclass(frozen=True)
class CollisionConfig:
    """
    Radii of the arm's capsules, the pairs never checked, the ground's height and the boxes.

    ``link_radius`` (5,) [m] is in joint order (the link each joint turns); ``disabled_pairs``
    holds sorted name pairs.
    """

    base_radius: float
    link_radius: tuple[float, ...]
    disabled_pairs: tuple[tuple[str, str], ...]
    ground_z: float = 0.0
    boxes: tuple[Box, ...] = ()

    def __post_init__(self) -> None:
        _check_length('collision.base_radius', self.base_radius)
        radii = tuple(self.link_radius)
        if len(radii) != JOINT_COUNT:
            raise ConfigError(f'collision.link_radius needs {JOINT_COUNT} values, got '
                              f'{len(radii)}')
        for value in radii:
            _check_length('collision.link_radius', value)
        object.__setattr__(self, 'base_radius', float(self.base_radius))
        object.__setattr__(self, 'link_radius', tuple(map(float, radii)))
        if not is_real_number(self.ground_z) or not math.isfinite(self.ground_z):
            raise ConfigError(f'environment.ground_z must be a finite number [m], got '
                              f'{self.ground_z!r}')
        object.__setattr__(self, 'ground_z', float(self.ground_z))
        object.__setattr__(self, 'disabled_pairs',
                           tuple(tuple(sorted(pair)) for pair in self.disabled_pairs))
        names = [box.name for box in self.boxes]
        if len(set(names)) != len(names):
            raise ConfigError(f'environment.boxes must be unique names, got {names!r}')

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> 'CollisionConfig':
        """Build from flat parameter names (``collision.base_radius``, ``environment.*``)."""
        def get(key: str) -> Any:
            if key not in params:
                raise ConfigError(f'missing parameter {key!r}')
            return params[key]

        pairs = []
        for text in get('collision.disabled_pairs') or ():
            pair = str(text).split()
            if len(pair) != 2:
                raise ConfigError(f"collision.disabled_pairs holds 'body body' strings, got "
                                  f'{text!r}')
            pairs.append(tuple(pair))
        boxes = []
        for name in params.get('environment.boxes') or ():
            prefix = f'environment.{name}.'
            # Unset, a key is missing from a file and None from ROS (a typed declaration).
            center = _vector(prefix + 'center', params.get(prefix + 'center'), name)
            size = _vector(prefix + 'size', params.get(prefix + 'size'), name)
            if min(size) <= 0.0:
                raise ConfigError(f'{prefix}size must be > 0 m along every axis, got {size}')
            yaw = params.get(prefix + 'yaw', 0.0)
            if not is_real_number(yaw) or not math.isfinite(yaw):
                raise ConfigError(f'{prefix}yaw must be a finite angle [rad], got {yaw!r}')
            boxes.append(Box(str(name), center, size, float(yaw)))
        return cls(base_radius=get('collision.base_radius'),
                   link_radius=tuple(get('collision.link_radius')),
                   disabled_pairs=tuple(pairs), ground_z=params.get('environment.ground_z', 0.0),
                   boxes=tuple(boxes))

    def body_names(self, arm: ArmConfig) -> tuple[str, ...]:
        """Return every body's name: base_link, the links, the ground, then the boxes."""
        return (BASE_FRAME, *map(link_name, arm.joint_names), GROUND,
                *(box.name for box in self.boxes))

    def check_names(self, arm: ArmConfig) -> None:
        """Raise ConfigError if a disabled pair or a box names a body wrongly."""
        known = self.body_names(arm)
        if len(set(known)) != len(known):
            raise ConfigError(f'a box takes the name of a body of the arm: {known!r}')
        for pair in self.disabled_pairs:
            for name in pair:
                if name not in known:
                    raise ConfigError(f'collision.disabled_pairs names {name!r}, not one of '
                                      f'{known}')


def _check_length(key: str, value: Any) -> None:
    if not is_real_number(value) or not math.isfinite(value) or value < 0.0:
        raise ConfigError(f'{key} must hold finite lengths >= 0 m, got {value!r}')


def _vector(key: str, values: Any, box: str) -> tuple[float, float, float]:
    """Return a box's centre or size as 3 floats [m]; ConfigError naming the box if not."""
    if values is None:
        raise ConfigError(f'box {box!r} (environment.boxes) has no {key}: give it 3 numbers '
                          '[m]')
    try:
        values = tuple(values) if not isinstance(values, (str, bytes)) else (values,)
    except TypeError:    # a single number
        values = (values,)
    if len(values) != 3 or not all(is_real_number(v) and math.isfinite(v) for v in values):
        raise ConfigError(f'{key} must be 3 finite numbers [m], got {values!r}')
    return tuple(float(v) for v in values)


def load_collision_config(path: str | pathlib.Path | None = None,
                          boxes_path: str | pathlib.Path | None = None) -> CollisionConfig:
    """
    Load the collision configuration from ``path`` (default: the packaged config/arm.yaml).

    ``boxes_path``: a parameter file whose ``environment.*`` parameters (boxes, ground_z) are
    read over those of ``path``.
    """
    params = load_parameter_file(path or default_config_path())
    if boxes_path is not None:
        params.update({key: value for key, value in load_parameter_file(boxes_path).items()
                       if key.startswith('environment.')})
    return CollisionConfig.from_parameters(params)


@functools.lru_cache(maxsize=1)
def nominal_collision() -> CollisionConfig:
    """Load the collision configuration of the packaged ``config/arm.yaml`` (once)."""
    return load_collision_config()


def arm_capsules(arm: ArmConfig, collision: CollisionConfig) -> list[Capsule]:
    """
    Return the arm's capsules with a radius > 0: base_link first, then the links in joint order.

    Link i's segment runs from its origin to joint i+1's origin in its frame, the last link's
    (the wrist roll's) is a sphere on the tool point.
    """
    # Imported here: core.urdf imports this module to draw the capsules.
    from arm_kinematics.core.urdf import joint_origins

    origins = joint_origins(arm)
    capsules = []
    if collision.base_radius > 0.0:
        capsules.append(Capsule(BASE_FRAME, None, (0.0, 0.0, 0.0), (0.0, 0.0, arm.l0),
                                collision.base_radius))
    for index, name in enumerate(arm.joint_names):
        radius = collision.link_radius[index]
        if radius <= 0.0:
            continue
        end = origins[index + 1][0] if index + 1 < len(origins) else (0.0, 0.0, 0.0)
        capsules.append(Capsule(link_name(name), index, (0.0, 0.0, 0.0),
                                tuple(float(v) for v in end), radius))
    return capsules
