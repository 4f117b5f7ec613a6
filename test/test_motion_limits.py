"""The planner's limits in the arm configuration: acceleration per joint, jerk optional."""

import math

from arm_kinematics.core.config import ArmConfig, ConfigError, default_config
import pytest
import yaml

ARM = default_config()


def test_the_packaged_arm_has_an_acceleration_limit_per_joint_and_no_jerk_limit():
    assert ARM.acceleration == (10.0, 10.0, 10.0, 15.0, 20.0)
    assert ARM.jerk is None
    assert 'joint_limits.jerk' not in ARM.to_parameters()


@pytest.mark.parametrize('jerk', [None, (100.0, 100.0, 100.0, 150.0, 200.0)])
def test_limits_round_trip_through_the_parameters(jerk):
    arm = ARM.replace(jerk=jerk)
    assert ArmConfig.from_parameters(arm.to_parameters()) == arm


@pytest.mark.parametrize('unset', [None, [], ()])
def test_an_unset_or_empty_jerk_parameter_is_unlimited(unset):
    params = {**ARM.to_parameters(), 'joint_limits.jerk': unset}
    assert ArmConfig.from_parameters(params).jerk is None


def test_a_parameter_file_may_set_the_jerk_limit(tmp_path):
    params = {**ARM.to_parameters(), 'joint_limits.jerk': [50.0] * 5}
    tree = {}
    for name, value in params.items():
        *parents, leaf = name.split('.')
        node = tree
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    path = tmp_path / 'arm.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': tree}}))
    assert ArmConfig.from_yaml(path).jerk == (50.0,) * 5


@pytest.mark.parametrize('change, words', [
    ({'acceleration': (10.0, 0.0, 10.0, 10.0, 10.0)},
     'joint_limits.acceleration of shoulder must be > 0'),
    ({'acceleration': (10.0,) * 4}, 'joint_limits.acceleration needs 5 values'),
    ({'jerk': (1.0, 1.0, 1.0, 1.0, -1.0)}, 'joint_limits.jerk of wrist_roll must be > 0'),
    ({'jerk': (1.0, 1.0, 1.0, 1.0, math.nan)}, 'joint_limits.jerk must be finite'),
    ({'jerk': (1.0,) * 3}, 'joint_limits.jerk needs 5 values'),
])
def test_bad_limits_are_named(change, words):
    with pytest.raises(ConfigError, match=words):
        ARM.replace(**change)


def test_a_missing_acceleration_limit_is_named():
    params = ARM.to_parameters()
    del params['joint_limits.acceleration']
    with pytest.raises(ConfigError, match="missing parameter 'joint_limits.acceleration'"):
        ArmConfig.from_parameters(params)
