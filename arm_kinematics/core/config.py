"""
The arm's configuration: geometry, joint names and joint limits (plain Python, no ROS).

One typed, validated object, :class:`ArmConfig`, read from ``config/arm.yaml`` (a ROS parameter
file) or from the flat parameter dictionary a node declares. Lengths in metres, angles in
radians, velocities in rad/s, accelerations in rad/s^2, jerks in rad/s^3, torques in N·m;
frames follow REP-103 (``base_link``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import pathlib
from typing import Any, Mapping, Optional, Sequence

from arm_kinematics.core.names import ARM_CONFIG, MOCK_CONFIG
import numpy as np
import yaml

JOINT_COUNT = 5
GEOMETRY_KEYS = ('l0', 'l1', 'l2', 'l3', 'd1', 'd2')
# Links that carry the arm's reach: a zero length would make the planar two-link solve degenerate.
POSITIVE_KEYS = ('l1', 'l2')
PER_JOINT_KEYS = ('lower', 'upper', 'velocity', 'acceleration', 'effort')
# Per-joint limits that may be left out (None: unlimited); a ROS parameter of type double[].
OPTIONAL_PER_JOINT_KEYS = ('jerk',)

_PACKAGE_DIR = pathlib.Path(__file__).resolve().parents[1]   # the arm_kinematics package
# Source tree (or symlink install) first, then a colcon install's share/ directory:
# <prefix>/lib/python3.X/site-packages/arm_kinematics -> <prefix>/share/arm_kinematics.
_CONFIG_CANDIDATES = (
    _PACKAGE_DIR.parent / ARM_CONFIG,
    *(p / 'share' / 'arm_kinematics' / ARM_CONFIG for p in _PACKAGE_DIR.parents[3:4]),
)


class ConfigError(ValueError):
    """The arm configuration is missing a key or holds an invalid value (the message names it)."""


def is_real_number(value: Any) -> bool:
    """Tell whether ``value`` is a real number: int, float or numpy scalar, but not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def finite_or_none(value: float) -> Optional[float]:
    """Return ``value`` as a float, or None when it is NaN or infinite (for YAML and JSON)."""
    return float(value) if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True)
class ArmConfig:
    """
    Geometry, joint names and limits of the 5-joint arm.

    Chain (frames base_link -> tool):
    ``Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4)``.

    l0: base to shoulder axis along z [m]; l1: upper arm [m]; l2: forearm [m];
    l3: wrist pitch axis to tool point along the tool axis [m]; d1: lateral offset, applied at
    the elbow and again at the wrist [m]; d2: tool point offset normal to the tool axis [m].
    Per-joint tuples are in ``joint_names`` order: position limits ``lower``/``upper`` [rad],
    ``velocity`` limit [rad/s], ``acceleration`` limit [rad/s^2], ``effort`` limit [N·m] and
    ``jerk`` limit [rad/s^3], or None for no jerk limit.
    """

    l0: float
    l1: float
    l2: float
    l3: float
    d1: float
    d2: float
    joint_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    effort: tuple[float, ...]
    jerk: Optional[tuple[float, ...]] = None

    def __post_init__(self) -> None:
        for key in GEOMETRY_KEYS:
            value = getattr(self, key)
            if not is_real_number(value):
                raise ConfigError(f'geometry.{key} must be a number, got {value!r}')
            if not math.isfinite(value) or value < 0.0:
                raise ConfigError(f'geometry.{key} must be a finite length >= 0 m, got {value!r}')
            object.__setattr__(self, key, float(value))
        for key in POSITIVE_KEYS:
            if getattr(self, key) <= 0.0:
                raise ConfigError(f'geometry.{key} must be > 0 m, got {getattr(self, key)!r}')
        names = tuple(self.joint_names)
        if len(names) != JOINT_COUNT or not all(isinstance(n, str) and n for n in names):
            raise ConfigError(
                f'joint_names must be {JOINT_COUNT} non-empty strings, got {names!r}')
        if len(set(names)) != JOINT_COUNT:
            raise ConfigError(f'joint_names must be unique, got {names!r}')
        object.__setattr__(self, 'joint_names', names)
        for key in PER_JOINT_KEYS:
            object.__setattr__(self, key, _joint_floats(key, getattr(self, key)))
        for name, lo, hi in zip(names, self.lower, self.upper):
            if not lo < hi:
                raise ConfigError(
                    f'joint_limits of {name}: lower ({lo}) must be below upper ({hi}) [rad]')
        if self.jerk is not None:
            object.__setattr__(self, 'jerk', _joint_floats('jerk', self.jerk))
        for key in ('velocity', 'acceleration', 'effort') + (('jerk',) if self.jerk else ()):
            for name, value in zip(names, getattr(self, key)):
                if value <= 0.0:
                    raise ConfigError(f'joint_limits.{key} of {name} must be > 0, got {value}')

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> 'ArmConfig':
        """
        Build from flat ROS parameter names (``geometry.l0``, ``joint_limits.lower``, ...).

        An optional limit (``joint_limits.jerk``) that is absent, None or empty is unlimited.
        """
        def get(key: str) -> Any:
            if key not in params:
                raise ConfigError(f'missing parameter {key!r}')
            return params[key]

        return cls(
            **{key: get('geometry.' + key) for key in GEOMETRY_KEYS},
            joint_names=tuple(get('joint_names')),
            **{key: tuple(get('joint_limits.' + key)) for key in PER_JOINT_KEYS},
            **{key: tuple(params['joint_limits.' + key]) if params.get('joint_limits.' + key)
               else None for key in OPTIONAL_PER_JOINT_KEYS},
        )

    @classmethod
    def from_yaml(cls, path: str | pathlib.Path) -> 'ArmConfig':
        """Load a ROS parameter file; the parameters are read under its ``/**`` node key."""
        return cls.from_parameters(load_parameter_file(path))

    def to_parameters(self) -> dict[str, Any]:
        """Flat ROS parameter names and values, the inverse of :meth:`from_parameters`."""
        params: dict[str, Any] = {'joint_names': list(self.joint_names)}
        params.update({'geometry.' + key: getattr(self, key) for key in GEOMETRY_KEYS})
        params.update({'joint_limits.' + key: list(getattr(self, key)) for key in PER_JOINT_KEYS})
        params.update({'joint_limits.' + key: list(getattr(self, key))
                       for key in OPTIONAL_PER_JOINT_KEYS if getattr(self, key) is not None})
        return params

    def replace(self, **changes: Any) -> 'ArmConfig':
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _joint_floats(key: str, values: Sequence[Any]) -> tuple[float, ...]:
    values = tuple(values)
    if len(values) != JOINT_COUNT:
        raise ConfigError(f'joint_limits.{key} needs {JOINT_COUNT} values, got {len(values)}')
    out = []
    for value in values:
        if not is_real_number(value):
            raise ConfigError(f'joint_limits.{key} must hold numbers, got {value!r}')
        if not math.isfinite(value):
            raise ConfigError(f'joint_limits.{key} must be finite, got {value!r}')
        out.append(float(value))
    return tuple(out)


def load_parameter_file(path: str | pathlib.Path, node_key: str = '/**') -> dict[str, Any]:
    """Read a ROS parameter YAML file into flat dotted names for ``node_key``."""
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f'cannot read parameter file {path}: {error}') from error
    try:
        section = document[node_key]['ros__parameters']
    except (KeyError, TypeError):
        raise ConfigError(f"{path} has no '{node_key}: ros__parameters:' section") from None
    return _flatten(section)


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = prefix + str(key)
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def default_config_path() -> pathlib.Path:
    """Find the packaged ``config/arm.yaml``: the source tree first, then colcon's share/."""
    for candidate in _CONFIG_CANDIDATES:
        if candidate.is_file():
            return candidate
    raise ConfigError('config/arm.yaml not found; looked in ' +
                      ', '.join(str(c) for c in _CONFIG_CANDIDATES))


def default_mock_config_path() -> pathlib.Path:
    """Return the packaged mock arm parameter file (``config/mock_hardware.yaml``)."""
    return default_config_path().parents[1] / MOCK_CONFIG


@functools.lru_cache(maxsize=1)
def default_config() -> ArmConfig:
    """Load the arm of ``config/arm.yaml`` (once)."""
    return ArmConfig.from_yaml(default_config_path())
