"""The running mock arm's true dynamics, read over ROS from its read-only parameters."""

from __future__ import annotations

from typing import NamedTuple

from arm_kinematics.core.config import ArmConfig, ConfigError
from arm_kinematics.core.inertials import (
    ArmInertials, JOINT_KEYS, JOINT_PREFIX, LINK_KEYS, LINK_PREFIX)
from arm_kinematics.core.names import absolute, MOCK_HARDWARE_NODE
from arm_kinematics.dynamics.per_joint import ArmDynamics, PARAMETER_NAMES
from arm_kinematics.dynamics.rigid_body import RigidBodyArm, TRUTH_PREFIX
from arm_kinematics.dynamics.simulation import MODEL_PARAMETER, PLANT_MODELS, RIGID_BODY
from arm_kinematics.ros.session import ClientTimeout, RosSession

# The mock's node name, as mock_hardware creates it.
MOCK_NODE = absolute(MOCK_HARDWARE_NODE)
# Wait for the mock's answer at most this long [s].
TRUTH_TIMEOUT_S = 5.0
PER_JOINT_NAMES = tuple('dynamics.' + name for name in PARAMETER_NAMES)
INERTIAL_NAMES = (*(TRUTH_PREFIX + LINK_PREFIX + key for key in LINK_KEYS),
                  *(TRUTH_PREFIX + JOINT_PREFIX + key for key in JOINT_KEYS))


class MockTruth(NamedTuple):
    """The mock's plant (``model``) and both plants' true parameters."""

    model: str
    dynamics: ArmDynamics         # the per_joint plant's parameters
    inertials: ArmInertials       # the rigid_body plant's parameters

    def per_joint(self, arm: ArmConfig) -> ArmDynamics:
        """
        Return the per-joint model the plant is, each joint alone at the hold pose (all 0).

        The per_joint plant's own parameters; for the rigid body its exact per-joint special
        case (:meth:`RigidBodyArm.per_joint_equivalent`): what the derivation's experiments
        identify, one joint moving and the others held.
        """
        if self.model == RIGID_BODY:
            return RigidBodyArm(arm, self.inertials).per_joint_equivalent()
        return self.dynamics


def read_truth(session: RosSession, arm: ArmConfig, target: str = MOCK_NODE,
               timeout: float = TRUTH_TIMEOUT_S) -> MockTruth:
    """
    Ask a running mock_hardware for its true dynamics (its read-only ``dynamics.*``).

    Raises ConfigError if the node does not answer within ``timeout`` [s] or the values are
    invalid.
    """
    try:
        values = session.get_parameters(
            target, [MODEL_PARAMETER, *PER_JOINT_NAMES, *INERTIAL_NAMES], timeout)
    except ClientTimeout as error:
        raise ConfigError(f'{target} is not running or does not answer: {error}') from None
    model = values[MODEL_PARAMETER]
    if model not in PLANT_MODELS:
        raise ConfigError(f'{target} has {MODEL_PARAMETER} {model!r}, not one of '
                          f'{", ".join(PLANT_MODELS)}')
    return MockTruth(model, ArmDynamics.from_parameters(values),
                     ArmInertials.from_parameters(values, TRUTH_PREFIX, arm.joint_names))
