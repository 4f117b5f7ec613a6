"""Pose IK for a 5-joint arm: exact positions, the nearest reachable orientation."""

import math

from arm_kinematics.config import default_config
from arm_kinematics.kinematics import (
    fk_base_to_tool, ik_pose, IKStatus, rotation_z)
import numpy as np
import pytest

ARM = default_config()


def rotation_about(axis, angle):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew


def test_reachable_poses_have_zero_error():
    for q in np.random.default_rng(0).uniform(-math.pi, math.pi, (1000, 5)):
        target = fk_base_to_tool(q, ARM)
        result = ik_pose(target[:3, 3], target[:3, :3], ARM)
        assert result.ik.ok, result.ik.message
        assert result.orientation_error < 1e-12
        np.testing.assert_allclose(fk_base_to_tool(result.ik.best, ARM), target, atol=1e-9)


@pytest.mark.parametrize('d1', [0.0, ARM.d1])
def test_tilting_the_tool_out_of_the_plane_costs_alpha(d1):
    """
    Tilt the tool by alpha out of the arm's plane: that costs alpha.

    With d1 > 0 the other base yaw (a plane turned by 2 asin(2 d1 / R)) may come nearer.
    """
    arm = ARM.replace(d1=d1)
    rng = np.random.default_rng(1)
    for _ in range(500):
        q = rng.uniform(-1.0, 1.0, 5)
        reachable = fk_base_to_tool(q, arm)
        axis = np.cross(rotation_z(q[0])[:3, 1], reachable[:3, 0])
        alpha = rng.uniform(0.0, 0.5)
        tilted = rotation_about(axis, alpha * rng.choice([-1, 1])) @ reachable[:3, :3]
        result = ik_pose(reachable[:3, 3], tilted, arm)
        assert result.ik.ok
        if d1 == 0.0:   # front and back share one plane: alpha is the least error
            assert result.orientation_error == pytest.approx(alpha, abs=1e-9)
        else:
            assert result.orientation_error <= alpha + 1e-9
        reached = fk_base_to_tool(result.ik.best, arm)
        np.testing.assert_allclose(reached[:3, 3], reachable[:3, 3], atol=1e-9)
        cosine = (np.trace(reached[:3, :3].T @ tilted) - 1) / 2
        assert math.acos(min(1.0, cosine)) == pytest.approx(result.orientation_error, abs=1e-7)


def test_unreachable_positions_keep_their_reason():
    result = ik_pose((2.0, 0.0, 0.1), np.eye(3), ARM)
    assert result.ik.status is IKStatus.OUT_OF_REACH
    result = ik_pose((math.nan, 0.0, 0.1), np.eye(3), ARM)
    assert result.ik.status is IKStatus.NOT_FINITE
    with pytest.raises(ValueError, match='finite'):
        ik_pose((0.25, 0.0, 0.1), np.full((3, 3), math.nan), ARM)
