"""
The mock arm's plants by name (``dynamics.model``): what a plant answers, the registry (no ROS).

:class:`~arm_kinematics.dynamics.simulation.ArmSimulation` picks its plant from :data:`PLANTS`.
A plant is the arm's true dynamics (:class:`Plant`); its kind (:class:`PlantKind`) names it,
declares the read-only ``dynamics.*`` parameters of its truth, builds the plant from that truth
and reports it. A new plant: a module in ``dynamics/`` with its Plant and PlantKind, and its
line in :data:`PLANTS`. The mock (``nodes/mock_hardware.py``), ``arm-kinematics mock-params``
and the simulation's report then take it as they take these two.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Protocol

from arm_kinematics.core.config import ArmConfig, ConfigError
from arm_kinematics.core.registry import Registry
from arm_kinematics.dynamics.per_joint import ArmDynamics, PerJointPlant
from arm_kinematics.dynamics.rigid_body import RigidBodyPlant
import numpy as np

# The mock's parameter that picks the plant.
MODEL_PARAMETER = 'dynamics.model'


class Plant(Protocol):
    """
    The arm's true dynamics, as the simulation integrates them; arrays (J,) in joint order.

    ``tau``: motor torque [N m]; friction is ``damping * qd + coulomb * sign(qd)``.
    """

    damping: np.ndarray     # viscous friction B [N m s/rad]
    coulomb: np.ndarray     # Coulomb friction Fc [N m]

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return the holding torque g(q) [N m]."""

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return M(q) + armature (J, J) [kg m^2]."""

    def inverse_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return the inverse of :meth:`mass_matrix` (J, J)."""

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Return C(q, qd) qd + g(q) [N m]."""

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Return the torque [N m] that gives ``qdd`` [rad/s^2], friction left out."""

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return qdd [rad/s^2] under ``tau`` [N m], friction left out."""

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Return the friction torque B qd + Fc sign(qd) [N m]."""


class PlantKind(Protocol):
    """A kind of plant: its name, its truth's parameters, how it is built and reported."""

    name: str               # as core.registry spells it: 'rigid-body'
    truth: str              # the keyword of its truth in ArmSimulation and MockTruth

    def parameters(self) -> dict[str, tuple[Any, str]]:
        """Return its truth's mock parameters: name -> (packaged default, description)."""

    def from_parameters(self, values: Mapping[str, Any], arm: ArmConfig) -> Any:
        """Return its truth from those parameters' values (ConfigError naming a bad one)."""

    def build(self, arm: ArmConfig, truth: Optional[Any] = None) -> Plant:
        """Return the plant of ``truth`` (None: the mock's packaged truth)."""

    def per_joint(self, arm: ArmConfig, truth: Any) -> ArmDynamics:
        """Return the per-joint model the plant is at the hold pose (every joint at 0)."""

    def report(self, arm: ArmConfig, truth: Any) -> list[str]:
        """Return the text report of its truth (lines)."""


# Every plant, the default first. A new plant: one line here.
PLANTS: Registry[PlantKind] = Registry(
    MODEL_PARAMETER, (RigidBodyPlant(), PerJointPlant()), error=ConfigError)
DEFAULT_PLANT_MODEL = PLANTS.names[0]


def make_plant(arm: ArmConfig, model: str = DEFAULT_PLANT_MODEL, **truths: Any) -> Plant:
    """
    Return the plant ``model`` names (either spelling), from its truth in ``truths``.

    ``truths`` by each kind's keyword (``dynamics``, ``inertials``); a missing or None one is
    the mock's packaged truth (``config/mock_hardware.yaml``). ConfigError for an unknown model.
    """
    kind = PLANTS.get(model)
    return kind.build(arm, truths.get(kind.truth))
