"""Pose IK for a 5-joint arm: exact positions, the nearest reachable orientation."""

import math

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import (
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


def random_rotations(count, rng):
    """Uniform random rotations (from normalised Gaussian quaternions)."""
    from arm_kinematics.core.kinematics import quaternion_to_matrix
    quats = rng.normal(size=(count, 4))
    return [quaternion_to_matrix(q / np.linalg.norm(q)) for q in quats]


def angle_between(a, b):
    return math.acos(min(1.0, max(-1.0, (np.trace(a.T @ b) - 1) / 2)))


def test_any_orientation_gets_the_nearest_reachable_one():
    """
    Arbitrary orientations, even ones whose projected pitch the arm cannot take there.

    Brute force over every pitch (a fine grid) at both base yaws, each with its best roll,
    keeping only what ik() can reach on that facing: nothing beats the answer.
    """
    from arm_kinematics.core.kinematics import ik, rotation_x, rotation_y
    rng = np.random.default_rng(4)
    grid = np.linspace(-math.pi, math.pi, 361)
    step = grid[1] - grid[0]
    rolls = np.array([rotation_x(r)[:3, :3] for r in grid])
    for rotation in random_rotations(60, rng) + [rotation_z(math.pi)[:3, :3]]:
        position = rng.uniform([0.1, -0.3, -0.1], [0.45, 0.3, 0.3])
        result = ik_pose(position, rotation, ARM)
        if not result.ik.ok:
            continue
        reached = fk_base_to_tool(result.ik.best, ARM)
        np.testing.assert_allclose(reached[:3, 3], position, atol=1e-12)
        assert angle_between(reached[:3, :3], rotation) == pytest.approx(
            result.orientation_error, abs=1e-7)
        best = math.inf
        for pitch in grid:
            for yaw in {round(s.q[0], 12) for s in ik(position, ARM, pitch=pitch).solutions}:
                candidates = (rotation_z(yaw) @ rotation_y(pitch))[:3, :3] @ rolls
                cosine = (np.einsum('nij,ij->n', candidates, rotation) - 1) / 2
                best = min(best, float(np.arccos(np.clip(cosine, -1, 1)).min()))
        assert result.orientation_error <= best + 1e-9
        assert result.orientation_error >= best - 2 * step   # the grid is that coarse


def test_the_backward_tool_found_by_fuzzing():
    """(0.375, 0, 0) with the tool turned back: its projected pitch is out of reach there."""
    result = ik_pose((0.375, 0.0, 0.0), rotation_z(math.pi)[:3, :3], ARM)
    assert result.ik.ok
    np.testing.assert_allclose(fk_base_to_tool(result.ik.best, ARM)[:3, 3], (0.375, 0, 0),
                               atol=1e-12)
