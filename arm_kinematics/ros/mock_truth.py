"""The running mock arm's true dynamics, read over ROS from its read-only parameters."""

from __future__ import annotations

from arm_kinematics.core.config import ConfigError
from arm_kinematics.dynamics.per_joint import ArmDynamics, PARAMETER_NAMES
from arm_kinematics.ros.session import ClientTimeout, RosSession

# The mock's node name, as mock_hardware creates it.
MOCK_NODE = '/mock_hardware'
# Wait for the mock's answer at most this long [s].
TRUTH_TIMEOUT_S = 5.0


def read_true_dynamics(session: RosSession, target: str = MOCK_NODE,
                       timeout: float = TRUTH_TIMEOUT_S) -> ArmDynamics:
    """
    Ask a running mock_hardware for its true dynamics (its read-only ``dynamics.*``).

    Raises ConfigError if the node does not answer within ``timeout`` [s] or the values are
    invalid.
    """
    names = ['dynamics.' + name for name in PARAMETER_NAMES]
    try:
        values = session.get_parameters(target, names, timeout)
    except ClientTimeout as error:
        raise ConfigError(f'{target} is not running or does not answer: {error}') from None
    return ArmDynamics.from_parameters(values)
