"""
The arm's inertial parameters, validated, and their loading (plain Python and numpy, no ROS).

Per moving link (``<joint>_link``, the link each joint turns, in joint_names order): mass m
[kg], centre of mass c in the link frame [m] and the inertia about the centre of mass, in axes
parallel to the link frame (ixx, ixy, ixz, iyy, iyz, izz) [kg m^2]. Per joint: the rotor
inertia reflected through the gearbox, ``armature`` [kg m^2]; viscous friction ``damping``
[N m s/rad]; Coulomb friction ``friction`` [N m].

Parameters (flat ROS names, every one an array of 5 doubles in joint_names order, like
``joint_limits.*``): ``inertial.mass``, ``inertial.com_x``, ``inertial.com_y``,
``inertial.com_z``, ``inertial.ixx``, ``inertial.ixy``, ``inertial.ixz``, ``inertial.iyy``,
``inertial.iyz``, ``inertial.izz``, ``joint_dynamics.armature``, ``joint_dynamics.damping``,
``joint_dynamics.friction``. ``config/arm.yaml`` holds the nominal arm (no prefix).

The core's: the URDF (:mod:`arm_kinematics.core.urdf`) is written from them, and the dynamics
(:mod:`arm_kinematics.dynamics.rigid_body`: the Pinocchio model, the mock arm's truth) build on
them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
from typing import Any, Mapping, Optional, Sequence

from arm_kinematics.core.config import (
    ConfigError, default_config, default_config_path, is_real_number, JOINT_COUNT,
    load_parameter_file)
import numpy as np

COM_KEYS = ('com_x', 'com_y', 'com_z')   # [m], link frame
INERTIA_KEYS = ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')   # about the COM [kg m^2]
LINK_KEYS = ('mass',) + COM_KEYS + INERTIA_KEYS
JOINT_KEYS = ('armature', 'damping', 'friction')
LINK_PREFIX = 'inertial.'
JOINT_PREFIX = 'joint_dynamics.'
# Principal moments may break the triangle inequality by this share of their sum (rounding).
TRIANGLE_TOLERANCE = 1e-9


def link_name(joint: str) -> str:
    """Name of the link a joint moves."""
    return f'{joint}_link'


@dataclasses.dataclass(frozen=True)
class ArmInertials:
    """
    Inertial parameters of the arm's moving links and its joints (SI units, joint order).

    ``mass`` (5,) [kg]; ``com`` (5, 3) [m], the centre of mass in the link frame; ``inertia``
    (5, 6) [kg m^2], (ixx, ixy, ixz, iyy, iyz, izz) about the centre of mass; ``armature``,
    ``damping``, ``friction`` (5,) per joint [kg m^2], [N m s/rad], [N m]. Link ``i`` is the
    one joint ``joint_names[i]`` turns (``<joint>_link``). Validated on construction:
    ConfigError names the parameter, the link (or joint) and the property violated.
    """

    joint_names: tuple[str, ...]
    mass: tuple[float, ...]
    com: tuple[tuple[float, float, float], ...]
    inertia: tuple[tuple[float, ...], ...]
    armature: tuple[float, ...]
    damping: tuple[float, ...]
    friction: tuple[float, ...]

    def __post_init__(self) -> None:
        names = tuple(self.joint_names)
        if len(names) != JOINT_COUNT or not all(isinstance(n, str) and n for n in names):
            raise ConfigError(f'joint_names must be {JOINT_COUNT} non-empty strings, '
                              f'got {names!r}')
        object.__setattr__(self, 'joint_names', names)
        links = [link_name(n) for n in names]
        mass = _floats(LINK_PREFIX + 'mass', self.mass, links)
        com = _rows(LINK_PREFIX + 'com', self.com, 3, links)
        inertia = _rows(LINK_PREFIX + 'inertia', self.inertia, 6, links)
        for link, m, values in zip(links, mass, inertia):
            if not m > 0.0:
                raise ConfigError(f'{LINK_PREFIX}mass of {link} must be > 0 kg, got {m!r}')
            _check_inertia(link, values)
        joint_values = {key: _floats(JOINT_PREFIX + key, getattr(self, key), names)
                        for key in JOINT_KEYS}
        for key, values in joint_values.items():
            for joint, value in zip(names, values):
                if value < 0.0:
                    raise ConfigError(f'{JOINT_PREFIX}{key} of {joint} must be >= 0, '
                                      f'got {value!r}')
        object.__setattr__(self, 'mass', mass)
        object.__setattr__(self, 'com', com)
        object.__setattr__(self, 'inertia', inertia)
        for key, values in joint_values.items():
            object.__setattr__(self, key, values)

    @property
    def link_names(self) -> tuple[str, ...]:
        """Return the moving links' names, ``<joint>_link`` in joint order."""
        return tuple(link_name(n) for n in self.joint_names)

    def inertia_matrix(self, index: int) -> np.ndarray:
        """Return link ``index``'s inertia about its centre of mass as a (3, 3) matrix."""
        return _inertia_matrix(self.inertia[index])

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], prefix: str = '',
                        joint_names: Optional[Sequence[str]] = None) -> 'ArmInertials':
        """
        Build from flat parameter names (``inertial.mass``, ``joint_dynamics.damping``, ...).

        Each name is looked up after ``prefix`` (``dynamics.`` for the mock's truth).
        ``joint_names`` default to ``params['joint_names']`` (arm.yaml holds both).
        """
        names = [prefix + LINK_PREFIX + key for key in LINK_KEYS]
        names += [prefix + JOINT_PREFIX + key for key in JOINT_KEYS]
        missing = [n for n in names if n not in params]
        if joint_names is None and 'joint_names' not in params:
            missing.insert(0, 'joint_names')
        if missing:
            raise ConfigError(f'missing parameter(s) {", ".join(missing)}')
        joint_names = tuple(params['joint_names'] if joint_names is None else joint_names)

        def column(key: str, group: str = LINK_PREFIX) -> list:
            name = prefix + group + key
            values = params[name]
            if isinstance(values, (str, bytes)) or not hasattr(values, '__len__'):
                raise ConfigError(f'{name} must be a list of {JOINT_COUNT} numbers, '
                                  f'got {values!r}')
            if len(values) != len(joint_names):
                raise ConfigError(f'{name} needs {len(joint_names)} values (one per link, '
                                  f'joint_names order), got {len(values)}')
            return list(values)

        com = list(zip(*(column(key) for key in COM_KEYS)))
        inertia = list(zip(*(column(key) for key in INERTIA_KEYS)))
        return cls(joint_names=joint_names, mass=tuple(column('mass')), com=tuple(com),
                   inertia=tuple(inertia),
                   **{key: tuple(column(key, JOINT_PREFIX)) for key in JOINT_KEYS})

    def to_parameters(self, prefix: str = '') -> dict[str, list[float]]:
        """Return flat parameter names and values, the inverse of :meth:`from_parameters`."""
        params = {prefix + LINK_PREFIX + 'mass': list(self.mass)}
        for index, key in enumerate(COM_KEYS):
            params[prefix + LINK_PREFIX + key] = [row[index] for row in self.com]
        for index, key in enumerate(INERTIA_KEYS):
            params[prefix + LINK_PREFIX + key] = [row[index] for row in self.inertia]
        for key in JOINT_KEYS:
            params[prefix + JOINT_PREFIX + key] = list(getattr(self, key))
        return params

    def replace(self, **changes: Any) -> 'ArmInertials':
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _floats(name: str, values: Sequence[Any], owners: Sequence[str]) -> tuple[float, ...]:
    """Return values as finite floats, one per owner; ConfigError naming the owner otherwise."""
    values = tuple(values)
    if len(values) != len(owners):
        raise ConfigError(f'{name} needs {len(owners)} values, got {len(values)}')
    for owner, value in zip(owners, values):
        if not is_real_number(value) or not math.isfinite(value):
            raise ConfigError(f'{name} of {owner} must be a finite number, got {value!r}')
    return tuple(float(v) for v in values)


def _rows(name: str, rows: Sequence[Sequence[Any]], width: int,
          owners: Sequence[str]) -> tuple[tuple[float, ...], ...]:
    rows = tuple(rows)
    if len(rows) != len(owners):
        raise ConfigError(f'{name} needs {len(owners)} rows, got {len(rows)}')
    out = []
    for owner, row in zip(owners, rows):
        row = tuple(row)
        if len(row) != width:
            raise ConfigError(f'{name} of {owner} needs {width} values, got {len(row)}')
        out.append(_floats(name, row, [owner] * width))
    return tuple(out)


def _inertia_matrix(values: Sequence[float]) -> np.ndarray:
    ixx, ixy, ixz, iyy, iyz, izz = values
    return np.array(((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz)))


def _check_inertia(link: str, values: Sequence[float]) -> None:
    """Raise ConfigError naming the link unless its inertia is positive definite, physical."""
    moments = np.linalg.eigvalsh(_inertia_matrix(values))     # ascending, symmetric by build
    shown = ', '.join(f'{m:.6g}' for m in moments)
    if not moments[0] > 0.0:
        raise ConfigError(f'{LINK_PREFIX}inertia of {link} is not positive definite: '
                          f'principal moments {shown} kg m^2')
    if moments[0] + moments[1] < moments[2] - TRIANGLE_TOLERANCE * moments.sum():
        raise ConfigError(f'{LINK_PREFIX}inertia of {link} breaks the triangle inequality of '
                          f'its principal moments ({shown} kg m^2: the two smallest must sum '
                          'to at least the largest)')


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------

def load_inertials(path: str | pathlib.Path | None = None, node_key: str = '/**',
                   prefix: str = '',
                   joint_names: Optional[Sequence[str]] = None) -> ArmInertials:
    """
    Load inertials from a ROS parameter file (default: the nominal arm, ``config/arm.yaml``).

    ``node_key`` is tried as given, with a leading '/' and as ``/**``; ``joint_names`` default
    to the file's, else to the packaged arm's.
    """
    path = pathlib.Path(path or default_config_path())
    for key in dict.fromkeys((node_key, '/' + node_key.lstrip('/'), '/**')):
        try:
            params = load_parameter_file(path, node_key=key)
        except ConfigError as error:
            if 'ros__parameters' not in str(error):
                raise
            continue
        if joint_names is None and 'joint_names' not in params:
            joint_names = default_config().joint_names
        try:
            return ArmInertials.from_parameters(params, prefix, joint_names)
        except ConfigError as error:
            raise ConfigError(f'{path}: {error}') from None
    raise ConfigError(f"{path} has no '{node_key}: ros__parameters:' section")


@functools.lru_cache(maxsize=1)
def nominal_inertials() -> ArmInertials:
    """Return the packaged arm's nominal inertials (``config/arm.yaml``, read once)."""
    return load_inertials()
