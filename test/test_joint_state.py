"""Matching joint states by name: order, extras, and every malformed case named."""

import math

from arm_kinematics.core.joint_state import (
    JointStateError, MAX_JOINT_NAMES, NonFiniteJointError, select_positions)
import numpy as np
import pytest

JOINTS = ('base_yaw', 'shoulder', 'elbow', 'wrist_pitch', 'wrist_roll')


def test_any_order_and_extra_joints():
    names = ['gripper', 'wrist_roll', 'elbow', 'base_yaw', 'wrist_pitch', 'shoulder']
    values = [9.0, 5.0, 3.0, 1.0, 4.0, 2.0]
    np.testing.assert_array_equal(select_positions(names, values, JOINTS), [1, 2, 3, 4, 5])


@pytest.mark.parametrize('names, values, error, words', [
    (JOINTS[:4], [0.0] * 4, JointStateError, 'missing joint(s) wrist_roll'),
    ((), (), JointStateError, 'missing joint(s) base_yaw'),
    (JOINTS, [0.0] * 3, JointStateError, '5 names but 3 position values'),
    (JOINTS + ('elbow',), [0.0] * 6, JointStateError, "joint 'elbow' is given twice"),
    (JOINTS, [0.0, math.inf, 0.0, math.nan, 0.0], NonFiniteJointError,
     'position of shoulder, wrist_pitch is not finite'),
    (['j%d' % i for i in range(MAX_JOINT_NAMES + 1)], [], JointStateError, 'more than the'),
    (JOINTS, [0.0, 1e308, 1e308, 0.0, 0.0], JointStateError,
     'position of shoulder, elbow is beyond +-1e+06'),
    (['x' * 10**6], [0.0], JointStateError, 'got ' + 'x' * 40 + '...)'),
    ([f'extra{i}' for i in range(20)], [0.0] * 20, JointStateError, 'extra7 and 12 more'),
])
def test_malformed_states_are_named(names, values, error, words):
    with pytest.raises(error) as info:
        select_positions(names, values, JOINTS)
    assert words in str(info.value)
