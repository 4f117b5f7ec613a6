"""
Per-joint dynamics of the arm, doc/derivation.md's model (plain numpy, no ROS).

Each joint i, independently::

    tau = I * qdd + B * qd + G(q) + Fc * sign(qd),     G(q) = gc * cos(q) + gs * sin(q)

tau [N m] is the motor torque, q [rad], qd [rad/s], qdd [rad/s^2]; I [kg m^2] inertia, B
[N m s/rad] viscous friction, G [N m] the torque that holds the joint still against gravity,
Fc [N m] Coulomb friction (optional, 0 when not modelled). The model is linear in
(I, B, gc, gs, Fc), which is what identification fits (:func:`regressor`).

Sign of G: G is the motor torque that holds the joint, so gravity's own torque on it is -G.
A positive shoulder, elbow or wrist pitch angle tips its link down (the chain's ``Ry`` turns x
towards -z), so gravity pulls those joints towards positive q and a level link needs a
negative holding torque: gc < 0 (the packaged shoulder: gc = -0.882 N m, G(0) = -0.882 N m;
doc/derivation.md reports the magnitude 0.882). With zero torque, qdd = -G / I > 0 at q = 0: the
arm falls towards positive q, as the rigid-body model (:mod:`.rigid_body`) and the URDF say.
Under this model each joint is alone (no coupling); it is the mock's alternative plant
(``dynamics.model: per_joint``) and the model doc/derivation.md's experiments are exact on.

Arrays: per-joint parameters have shape (5,); states (5,) or (N, 5), in joint_names order.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Any, Mapping, Optional

from arm_kinematics.core.config import (
    ConfigError, default_mock_config_path, is_real_number, JOINT_COUNT, load_parameter_file)
from arm_kinematics.core.names import MOCK_HARDWARE_NODE
import numpy as np

PARAMETER_NAMES = ('inertia', 'damping', 'gravity_cos', 'gravity_sin', 'coulomb')


@dataclasses.dataclass(frozen=True)
class ArmDynamics:
    """The model's parameters per joint, each a tuple in joint_names order (SI units)."""

    inertia: tuple[float, ...]       # I [kg m^2], > 0
    damping: tuple[float, ...]       # B [N m s/rad], >= 0
    gravity_cos: tuple[float, ...]   # gc [N m]
    gravity_sin: tuple[float, ...]   # gs [N m]
    coulomb: tuple[float, ...]       # Fc [N m], >= 0

    def __post_init__(self) -> None:
        for name in PARAMETER_NAMES:
            values = tuple(getattr(self, name))
            if len(values) != JOINT_COUNT:
                raise ConfigError(
                    f'dynamics.{name} needs {JOINT_COUNT} values, got {len(values)}')
            if not all(is_real_number(v) and math.isfinite(v) for v in values):
                raise ConfigError(f'dynamics.{name} must hold finite numbers, got {values!r}')
            object.__setattr__(self, name, tuple(float(v) for v in values))
        if min(self.inertia) <= 0.0:
            raise ConfigError(f'dynamics.inertia must be > 0 kg m^2, got {self.inertia}')
        for name in ('damping', 'coulomb'):
            if min(getattr(self, name)) < 0.0:
                raise ConfigError(f'dynamics.{name} must be >= 0, got {getattr(self, name)}')

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> 'ArmDynamics':
        """Build from flat parameter names ``dynamics.inertia`` and so on."""
        missing = [n for n in PARAMETER_NAMES if 'dynamics.' + n not in params]
        if missing:
            names = ', '.join('dynamics.' + n for n in missing)
            raise ConfigError(f'missing parameter(s) {names}')
        return cls(**{name: tuple(params['dynamics.' + name]) for name in PARAMETER_NAMES})

    def to_parameters(self) -> dict[str, list[float]]:
        """Return flat parameter names and values, the inverse of :meth:`from_parameters`."""
        return {'dynamics.' + name: list(getattr(self, name)) for name in PARAMETER_NAMES}

    def as_array(self) -> np.ndarray:
        """Return the parameters as (5 joints, 5 params), columns in PARAMETER_NAMES order."""
        return np.array([getattr(self, name) for name in PARAMETER_NAMES]).T

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return the holding torque G(q) [N m] for q [rad], shape (5,) or (N, 5)."""
        return holding_torque(np.asarray(self.gravity_cos), np.asarray(self.gravity_sin), q)

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Return the motor torque [N m] that gives acceleration qdd at state (q, qd)."""
        return (np.asarray(self.inertia) * qdd + np.asarray(self.damping) * qd
                + self.gravity(q) + np.asarray(self.coulomb) * np.sign(qd))

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return the acceleration qdd [rad/s^2] under motor torque tau [N m] at (q, qd)."""
        friction = np.asarray(self.damping) * qd + np.asarray(self.coulomb) * np.sign(qd)
        return (tau - friction - self.gravity(q)) / np.asarray(self.inertia)


def holding_torque(gc: np.ndarray, gs: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return G(q) = gc cos q + gs sin q [N m], the torque that holds each joint still."""
    return gc * np.cos(q) + gs * np.sin(q)


class PerJointArm:
    """
    The per-joint model behind the same calls as :class:`.rigid_body.RigidBodyArm`.

    M is diag(I), there is no Coriolis term and g(q) = G(q); friction is B v + Fc sign(v),
    which, as for the rigid body, :meth:`inverse_dynamics` and :meth:`forward_dynamics` leave
    out. Vectors (5,) in joint order, SI units.
    """

    def __init__(self, dynamics: ArmDynamics) -> None:
        self.dynamics = dynamics
        self.inertia = np.array(dynamics.inertia)
        self.damping = np.array(dynamics.damping)
        self.coulomb = np.array(dynamics.coulomb)
        self.has_coulomb = bool(np.any(self.coulomb > 0.0))
        self._gc, self._gs = np.array(dynamics.gravity_cos), np.array(dynamics.gravity_sin)
        self._inverse_mass = np.diag(1.0 / self.inertia)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return G(q) [N m]."""
        return holding_torque(self._gc, self._gs, q)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return diag(I) (5, 5) [kg m^2]."""
        return np.diag(self.inertia)

    def inverse_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return diag(1 / I) (5, 5)."""
        return self._inverse_mass.copy()

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return G(q) [N m] (no Coriolis or centrifugal torque in this model)."""
        return self.gravity(q)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Return I a + G(q) [N m], friction not included."""
        return self.inertia * a + self.gravity(q)

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return (tau - G(q)) / I [rad/s^2]; subtract friction from tau first."""
        return (tau - self.gravity(q)) / self.inertia

    def friction(self, v: np.ndarray) -> np.ndarray:
        """Return B v + Fc sign(v) [N m]."""
        if self.has_coulomb:
            return self.damping * v + self.coulomb * np.sign(v)
        return self.damping * v


def regressor(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, coulomb: bool = False) -> np.ndarray:
    """
    Build the regressor Y of one joint, so that tau = Y @ (I, B, gc, gs[, Fc]).

    q, qd, qdd have shape (N,); returns (N, 4), or (N, 5) with the Coulomb column sign(qd).
    """
    columns = [qdd, qd, np.cos(q), np.sin(q)]
    if coulomb:
        columns.append(np.sign(qd))
    return np.column_stack(columns)


# The packaged mock arm parameter file (``config/mock_hardware.yaml``).
default_dynamics_path = default_mock_config_path


def load_dynamics(path: str | pathlib.Path | None = None,
                  node_key: str = MOCK_HARDWARE_NODE) -> ArmDynamics:
    """Load the ``dynamics.*`` parameters of ``node_key`` (or ``/**``) from a parameter file."""
    path = path or default_dynamics_path()
    for key in (node_key, '/' + node_key, '/**'):
        try:
            return ArmDynamics.from_parameters(load_parameter_file(path, node_key=key))
        except ConfigError as error:
            if 'ros__parameters' not in str(error):
                raise
    raise ConfigError(f"{path} has no '{node_key}: ros__parameters:' section")


class PerJointPlant:
    """
    The mock's plant ``per-joint``: doc/derivation.md's model, each joint alone (PerJointArm).

    Its truth is an :class:`ArmDynamics`, the mock's parameters ``dynamics.inertia``,
    ``damping``, ``gravity_cos``, ``gravity_sin`` and ``coulomb``.
    """

    name = 'per-joint'
    truth = 'dynamics'
    DESCRIPTIONS = {
        'dynamics.inertia': 'per-joint: true inertia I per joint [kg m^2]',
        'dynamics.damping': 'per-joint: true viscous friction B per joint [N m s/rad]',
        'dynamics.gravity_cos': 'per-joint: true holding torque gc per joint, G = gc cos q + gs '
                                'sin q [N m] (negative for a level link)',
        'dynamics.gravity_sin': 'per-joint: true holding torque gs per joint [N m]',
        'dynamics.coulomb': 'per-joint: true Coulomb friction Fc per joint [N m]',
    }

    def parameters(self) -> dict[str, tuple[Any, str]]:
        """Return the parameters of the truth: name -> (packaged default, description)."""
        return {name: (default, self.DESCRIPTIONS[name])
                for name, default in load_dynamics().to_parameters().items()}

    def from_parameters(self, values: Mapping[str, Any], arm: Any = None) -> ArmDynamics:
        """Return the truth of the parameters' values (ConfigError naming a bad one)."""
        return ArmDynamics.from_parameters(values)

    def build(self, arm: Any, truth: Optional[ArmDynamics] = None) -> PerJointArm:
        """Return the plant (``truth`` None: the packaged one)."""
        return PerJointArm(truth if truth is not None else load_dynamics())

    def per_joint(self, arm: Any, truth: ArmDynamics) -> ArmDynamics:
        """Return the per-joint model the plant is: its truth."""
        return truth

    def report(self, arm: Any, truth: ArmDynamics) -> list[str]:
        """Return the table of I, B, gc, gs, Fc per joint (lines)."""
        header = ('joint', 'I [kg m2]', 'B [N m s]', 'gc [N m]', 'gs [N m]', 'Fc [N m]')
        lines = [f'{header[0]:<14}' + ''.join(f'{h:>14}' for h in header[1:])]
        columns = [getattr(truth, name) for name in PARAMETER_NAMES]
        for index, name in enumerate(arm.joint_names):
            lines.append(f'{name:<14}' + ''.join(f'{c[index]:>14.6g}' for c in columns))
        lines.append('G = gc cos q + gs sin q, the torque that holds the joint; B: viscous '
                     'friction [N m s/rad]')
        return lines
