"""The running mock arm's true dynamics, read over ROS from its read-only parameters."""

from __future__ import annotations

from typing import NamedTuple

from arm_kinematics.core.config import ArmConfig, ConfigError
from arm_kinematics.core.inertials import ArmInertials
from arm_kinematics.core.names import absolute, MOCK_HARDWARE_NODE
from arm_kinematics.dynamics.per_joint import ArmDynamics
from arm_kinematics.dynamics.plants import MODEL_PARAMETER, PLANTS
from arm_kinematics.ros.session import ClientTimeout, RosSession

# The mock's node name, as mock_hardware creates it.
MOCK_NODE = absolute(MOCK_HARDWARE_NODE)
# Wait for the mock's answer at most this long [s].
TRUTH_TIMEOUT_S = 5.0


class MockTruth(NamedTuple):
    """The mock's plant (``model``, as PLANTS spells it) and both plants' true parameters."""

    model: str
    dynamics: ArmDynamics         # the per-joint plant's parameters
    inertials: ArmInertials       # the rigid-body plant's parameters

    def per_joint(self, arm: ArmConfig) -> ArmDynamics:
        """
        Return the per-joint model the plant is, each joint alone at the hold pose (all 0).

        The per-joint plant's own parameters; for the rigid body its exact per-joint special
        case (:meth:`RigidBodyArm.per_joint_equivalent`): what doc/derivation.md's experiments
        identify, one joint moving and the others held.
        """
        kind = PLANTS.get(self.model)
        return kind.per_joint(arm, getattr(self, kind.truth))


def read_truth(session: RosSession, arm: ArmConfig, target: str = MOCK_NODE,
               timeout: float = TRUTH_TIMEOUT_S) -> MockTruth:
    """
    Ask a running mock_hardware for its true dynamics (its read-only ``dynamics.*``).

    Raises ConfigError if the node does not answer within ``timeout`` [s] or the values are
    invalid.
    """
    names = [name for kind in PLANTS for name in kind.parameters()]
    try:
        values = session.get_parameters(target, [MODEL_PARAMETER, *names], timeout)
    except ClientTimeout as error:
        raise ConfigError(f'{target} is not running or does not answer: {error}') from None
    model = values[MODEL_PARAMETER]
    if model not in PLANTS:
        raise ConfigError(f'{target} has {MODEL_PARAMETER} {model!r}, not one of '
                          f'{", ".join(PLANTS.names)}')
    truths = {kind.truth: kind.from_parameters(values, arm) for kind in PLANTS}
    return MockTruth(PLANTS.get(model).name, **truths)
