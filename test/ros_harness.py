"""
Paths, deadlines and the mock's start shared by the node tests.

The session is arm_kinematics.ros.session. The mock runs in simulated time at
REAL_TIME_FACTOR on the per-joint plant, the one the per-joint identification models exactly.
"""

import pathlib

from arm_kinematics.nodes.mock_hardware import MockHardware
from arm_kinematics.ros.session import DEADLINE_S  # noqa: F401 (the tests' deadline [s])
from rclpy.parameter import Parameter

REPO = pathlib.Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'arm_kinematics' / 'lib' / 'arm_kinematics'
REAL_TIME_FACTOR = 10.0
# The per-joint identification is checked on the plant it models exactly, the per-joint one;
# on the rigid body only a joint moving alone is that model (test_the_derivations_protocol...).
PLANT = {'dynamics.model': 'per_joint'}


def start_mock(ros, **parameters):
    """Start mock_hardware in the session, in simulated time at REAL_TIME_FACTOR (per joint)."""
    parameters = {'use_sim_time': True, 'real_time_factor': REAL_TIME_FACTOR, **PLANT,
                  **parameters}
    return ros.add_node(MockHardware, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def mock_arguments(**parameters):
    """--ros-args of the installed mock_hardware in sim time at REAL_TIME_FACTOR (per joint)."""
    parameters = {'use_sim_time': 'true', 'real_time_factor': REAL_TIME_FACTOR, **PLANT,
                  **parameters}
    return [a for name, value in parameters.items() for a in ('-p', f'{name}:={value}')]
