"""The arm configuration: the packaged file, validation, and the parameter round trip."""

import math

from arm_kinematics.core.config import (
    ArmConfig, ConfigError, default_config, default_config_path, load_parameter_file)
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics
import numpy as np
import pytest
import yaml

DEFAULTS = {'l0': 0.10, 'l1': 0.20, 'l2': 0.20, 'l3': 0.08, 'd1': 0.02, 'd2': 0.03}
NAMES = ('base_yaw', 'shoulder', 'elbow', 'wrist_pitch', 'wrist_roll')


def test_packaged_config_holds_the_documented_arm():
    arm = default_config()
    for key, value in DEFAULTS.items():
        assert getattr(arm, key) == value
    assert arm.joint_names == NAMES
    assert arm.lower == (-math.pi,) * 5 and arm.upper == (math.pi,) * 5
    assert default_config_path().name == 'arm.yaml'


def test_parameters_round_trip():
    arm = default_config()
    assert ArmConfig.from_parameters(arm.to_parameters()) == arm
    params = load_parameter_file(default_config_path())
    assert params['geometry.l1'] == 0.2 and params['joint_names'][0] == 'base_yaw'


@pytest.mark.parametrize('change, words', [
    ({'l1': -0.2}, 'geometry.l1 must be a finite length >= 0'),
    ({'d2': math.nan}, 'geometry.d2 must be a finite length'),
    ({'l2': 0.0}, 'geometry.l2 must be > 0'),
    ({'l0': '0.1'}, 'geometry.l0 must be a number'),
    ({'joint_names': ('a', 'b', 'c', 'd')}, 'joint_names must be 5'),
    ({'joint_names': ('a', 'a', 'c', 'd', 'e')}, 'joint_names must be unique'),
    ({'lower': (0.0,) * 5, 'upper': (0.0,) * 5}, 'lower (0.0) must be below upper'),
    ({'lower': (-1.0,) * 4}, 'joint_limits.lower needs 5 values'),
    ({'upper': (1.0, 1.0, 1.0, 1.0, math.inf)}, 'joint_limits.upper must be finite'),
    ({'effort': (1.0, 1.0, 0.0, 1.0, 1.0)}, 'joint_limits.effort of elbow must be > 0'),
])
def test_invalid_values_are_named(change, words):
    with pytest.raises(ConfigError, match=words.replace('(', r'\(').replace(')', r'\)')):
        default_config().replace(**change)


def test_missing_parameter_and_bad_files_are_named(tmp_path):
    params = default_config().to_parameters()
    del params['geometry.d1']
    with pytest.raises(ConfigError, match="missing parameter 'geometry.d1'"):
        ArmConfig.from_parameters(params)
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump({'some_node': {'ros__parameters': {}}}))
    with pytest.raises(ConfigError, match="no '/\\*\\*: ros__parameters:' section"):
        ArmConfig.from_yaml(wrong)
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        ArmConfig.from_yaml(tmp_path / 'absent.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('/**: [unclosed')
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        ArmConfig.from_yaml(broken)


@pytest.mark.parametrize('number', [np.float32(0.25), np.float64(0.25), np.int64(1), 1, 0.25],
                         ids=lambda v: type(v).__name__)
def test_any_real_number_is_a_number(number):
    arm = default_config().replace(l1=number, effort=(number,) * 5)
    assert arm.l1 == float(number) and type(arm.l1) is float
    assert arm.effort == (float(number),) * 5
    dynamics = ArmDynamics(**{**vars(load_dynamics()), 'damping': (number,) * 5})
    assert dynamics.damping == (float(number),) * 5


@pytest.mark.parametrize('value', [True, np.bool_(True), '0.2', None])
def test_bools_and_strings_are_not_numbers(value):
    with pytest.raises(ConfigError, match='geometry.l1 must be a number'):
        default_config().replace(l1=value)
    with pytest.raises(ConfigError, match='joint_limits.effort must hold numbers'):
        default_config().replace(effort=(value,) * 5)
