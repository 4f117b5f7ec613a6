"""Property tests of the kinematics core: FK against doc/derivation.md, IK by round trips."""

import doctest
import math

from arm_kinematics.core import kinematics
from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import (
    Branch, fk_base_to_tool, fk_base_to_tool_batch, fk_position, fk_position_quaternion,
    fk_position_quaternion_batch, ik, ik_batch, IKStatus, quaternion_to_matrix, rotation_x,
    rotation_y, rotation_z, TOOL_DOWN_PITCH, translation)
import numpy as np
import pytest
from reference import fk_seed_product

ARM = default_config()
CASES = 3000
# Round-trip tolerances: positions [m], angles [rad], matrix entries [1].
POSITION_TOL = 1e-12
ANGLE_TOL = 1e-9
MATRIX_TOL = 1e-14
PITCHES = (TOOL_DOWN_PITCH, 0.0, math.pi / 4, -math.pi / 4, math.pi / 3, 2.5, -2.0)


def wrap(angle):
    """Angle difference folded into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def random_joints(count, seed=0):
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, 5))


# --- forward kinematics -------------------------------------------------------------------------

def test_matrices_are_the_derivations():
    """Dx, Dy, Dz, Rx, Ry, Rz exactly as written in doc/derivation.md."""
    a = 0.7
    c, s = math.cos(a), math.sin(a)
    d = 0.3
    assert np.array_equal(
        translation(z=d), [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, d], [0, 0, 0, 1]])
    assert np.array_equal(
        translation(x=d), [[1, 0, 0, d], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert np.array_equal(
        translation(y=d), [[1, 0, 0, 0], [0, 1, 0, d], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert np.array_equal(rotation_z(a), [[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    assert np.array_equal(rotation_y(a), [[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])
    assert np.array_equal(rotation_x(a), [[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def test_closed_form_fk_equals_product_of_the_derivations_matrices():
    for q in random_joints(CASES):
        np.testing.assert_allclose(fk_base_to_tool(q, ARM), fk_seed_product(q, ARM),
                                   rtol=0, atol=MATRIX_TOL)


def test_fk_worked_example_and_docstring():
    assert fk_position(np.zeros(5), ARM) == pytest.approx([0.48, 0.04, 0.13], abs=1e-15)
    failures, _ = doctest.testmod(kinematics)
    assert failures == 0


def test_fk_poses_are_rigid_transforms():
    poses = fk_base_to_tool_batch(random_joints(CASES), ARM)
    rotations = poses[:, :3, :3]
    identity = np.broadcast_to(np.eye(3), rotations.shape)
    np.testing.assert_allclose(rotations @ rotations.transpose(0, 2, 1), identity, atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-14)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0, 0, 0, 1.0], (CASES, 4)))


def test_batched_fk_equals_scalar_fk_across_chunks():
    q = random_joints(3 * kinematics.CHUNK_ROWS + 17, seed=1)
    batch = fk_base_to_tool_batch(q, ARM)
    for index in np.random.default_rng(2).choice(len(q), 300, replace=False):
        np.testing.assert_allclose(batch[index], fk_base_to_tool(q[index], ARM), rtol=0,
                                   atol=1e-15)


def test_quaternions_match_the_rotation_and_are_unit():
    q = random_joints(CASES, seed=3)
    positions, quats = fk_position_quaternion_batch(q, ARM)
    poses = fk_base_to_tool_batch(q, ARM)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(positions, poses[:, :3, 3], atol=0)
    for index in range(0, CASES, 7):
        position, quat = fk_position_quaternion(q[index], ARM)
        np.testing.assert_allclose(quat, quats[index], atol=1e-15)
        np.testing.assert_allclose(position, positions[index], atol=0)
        np.testing.assert_allclose(quaternion_to_matrix(quat), poses[index, :3, :3], atol=1e-14)


def test_fk_batch_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r'shape \(N, 5\)'):
        fk_base_to_tool_batch(np.zeros((3, 4)), ARM)


# --- inverse kinematics: round trips ------------------------------------------------------------

def reachable_targets(pitch, count, seed):
    """Targets the arm reaches with this pitch: FK of random joints whose sum q1+q2+q3 = pitch."""
    q = random_joints(count, seed)
    q[:, 3] = pitch - q[:, 1] - q[:, 2]
    return fk_base_to_tool_batch(q, ARM)[:, :3, 3], q


@pytest.mark.parametrize('pitch', PITCHES)
def test_fk_of_every_ik_branch_reaches_the_target_with_the_requested_orientation(pitch):
    targets, q = reachable_targets(pitch, CASES // 3, seed=int(100 * pitch) % 997)
    branch_counts = np.zeros(len(Branch), dtype=int)
    for target, roll in zip(targets, q[:, 4]):
        result = ik(target, ARM, pitch=pitch, roll=roll)
        assert result.ok, result.message
        for solution in result.solutions:
            branch_counts[solution.branch] += 1
            pose = fk_base_to_tool(solution.q, ARM)
            np.testing.assert_allclose(pose[:3, 3], target, rtol=0, atol=POSITION_TOL)
            q0, q1, q2, q3, q4 = solution.q
            expected = rotation_z(q0) @ rotation_y(pitch) @ rotation_x(roll)
            np.testing.assert_allclose(pose[:3, :3], expected[:3, :3], atol=1e-12)
            assert abs(wrap(q1 + q2 + q3 - pitch)) < ANGLE_TOL
            assert abs(wrap(q4 - roll)) < ANGLE_TOL
            assert np.all(solution.q >= ARM.lower) and np.all(solution.q <= ARM.upper)
    assert np.all(branch_counts > 0), f'some branch never produced: {branch_counts}'


def test_ik_of_fk_contains_the_original_joints():
    for q in random_joints(CASES, seed=5):
        result = ik(fk_position(q, ARM), ARM, pitch=q[1] + q[2] + q[3], roll=q[4])
        assert result.ok, result.message
        distance = min(np.max(np.abs(wrap(s.q - q))) for s in result.solutions)
        assert distance < ANGLE_TOL


def test_the_derivations_formulas_equal_the_front_elbow_up_branch():
    """The handwritten closed form (tool down), evaluated as written, is the FRONT_UP branch."""
    l0, l1, l2, l3, d1, d2 = ARM.l0, ARM.l1, ARM.l2, ARM.l3, ARM.d1, ARM.d2
    targets, _ = reachable_targets(TOOL_DOWN_PITCH, CASES, seed=6)
    checked = 0
    for x, y, z in targets:
        alpha0 = math.atan(x / y)
        theta0 = math.acos(2 * d1 / math.hypot(x, y)) - alpha0
        if y < 0:
            theta0 -= math.pi
        x2 = x * math.cos(theta0) + y * math.sin(theta0) - d2
        z2 = z - l0 + l3
        r = math.hypot(x2, z2)
        if x2 <= 0:   # doc/derivation.md's atan(z''/x'') assumes the wrist ahead of the shoulder
            continue
        alpha = -math.atan(z2 / x2)
        beta = -math.acos((l1 ** 2 + r ** 2 - l2 ** 2) / (2 * l1 * r))
        gamma = math.acos((l1 ** 2 + l2 ** 2 - r ** 2) / (2 * l1 * l2))
        psi1 = math.acos((l2 ** 2 + r ** 2 - l1 ** 2) / (2 * l2 * r))
        seed_q = np.array([theta0, alpha + beta, math.pi - gamma, (math.pi / 2 - alpha) - psi1, 0])
        result = ik((x, y, z), ARM)
        front_up = [s.q for s in result.solutions if s.branch is Branch.FRONT_UP]
        assert len(front_up) == 1
        np.testing.assert_allclose(wrap(front_up[0] - seed_q), 0, atol=1e-12)
        checked += 1
    assert checked > CASES // 2


def test_branch_labels_mean_what_they_say():
    """FRONT faces the target; UP puts the elbow above the shoulder-wrist line."""
    targets, _ = reachable_targets(TOOL_DOWN_PITCH, 500, seed=7)
    for target in targets:
        solutions = ik(target, ARM).solutions
        assert solutions                            # reachable: the loop below is not empty
        for solution in solutions:
            q0, q1, q2, q3, _ = solution.q
            reach = target[0] * math.cos(q0) + target[1] * math.sin(q0)
            front = solution.branch in (Branch.FRONT_UP, Branch.FRONT_DOWN)
            assert (reach >= -1e-12) if front else (reach <= 1e-12)
            # In the arm's plane: shoulder at the origin, elbow and wrist below/above it.
            elbow = np.array([ARM.l1 * math.cos(q1), -ARM.l1 * math.sin(q1)])
            wrist = elbow + ARM.l2 * np.array([math.cos(q1 + q2), -math.sin(q1 + q2)])
            above = wrist[0] * elbow[1] - wrist[1] * elbow[0]   # > 0: elbow left of the line
            above *= 1 if wrist[0] >= 0 else -1
            up = solution.branch in (Branch.FRONT_UP, Branch.BACK_UP)
            assert (above >= -1e-12) if up else (above <= 1e-12)


def test_without_seed_the_front_elbow_up_branch_comes_first():
    result = ik((0.25, 0.05, 0.05), ARM)
    assert [s.branch for s in result.solutions] == list(Branch)
    best_only = ik((0.25, 0.05, 0.05), ARM, all_branches=False)
    assert len(best_only.solutions) == 1
    np.testing.assert_array_equal(best_only.best, result.best)


def test_seed_picks_the_nearest_branch():
    target = (0.22, -0.08, 0.12)
    every = ik(target, ARM).solutions
    assert len(every) == 4
    for solution in every:
        seed = solution.q + 0.05
        ordered = ik(target, ARM, seed=seed).solutions
        assert ordered[0].branch is solution.branch
        distances = [np.sum((s.q - seed) ** 2) for s in ordered]
        assert distances == sorted(distances)


@pytest.mark.parametrize('elbow', [math.pi - 1e-7, -math.pi + 1e-9, 1e-8, math.pi])
def test_nearly_folded_or_stretched_elbows_stay_exact(elbow):
    """Near the elbow's ends the law of cosines loses digits; the half-angle form does not."""
    for q in random_joints(200, seed=13):
        q[2] = elbow
        q[3] = TOOL_DOWN_PITCH - q[1] - q[2]
        target = fk_position(q, ARM)
        solutions = ik(target, ARM, roll=q[4]).solutions
        assert solutions, target                    # made by FK: reachable, never empty
        for solution in solutions:
            np.testing.assert_allclose(fk_position(solution.q, ARM), target, rtol=0,
                                       atol=POSITION_TOL)


def test_degenerate_targets_give_no_duplicate_solutions():
    stretched = np.array([0.0, -0.3, 0.0, TOOL_DOWN_PITCH + 0.3, 0.0])   # straight elbow
    result = ik(fk_position(stretched, ARM), ARM)
    # Fully stretched, the back branches cannot reach; the front one has a single elbow solution.
    assert result.ok and [s.branch for s in result.solutions] == [Branch.FRONT_UP]
    on_cylinder = (0.0, 2 * ARM.d1, 0.0)   # reach 0: turning the base round gives the same arm
    result = ik(on_cylinder, ARM)
    assert result.ok
    assert {s.branch for s in result.solutions} == {Branch.FRONT_UP, Branch.FRONT_DOWN}
    for solution in result.solutions:
        np.testing.assert_allclose(fk_position(solution.q, ARM), on_cylinder, atol=POSITION_TOL)


# --- inverse kinematics: targets without a solution ---------------------------------------------

@pytest.mark.parametrize('target, pitch, status, words', [
    ((1.0, 0.0, 0.1), TOOL_DOWN_PITCH, IKStatus.OUT_OF_REACH, 'out of reach'),
    ((0.1, 0.0, 3.0), 0.0, IKStatus.OUT_OF_REACH, 'out of reach'),
    ((0.01, 0.02, 0.1), TOOL_DOWN_PITCH, IKStatus.INSIDE_OFFSET_CYLINDER, 'offset cylinder'),
    ((0.0, 0.0, 0.0), TOOL_DOWN_PITCH, IKStatus.INSIDE_OFFSET_CYLINDER, 'offset cylinder'),
    ((math.nan, 0.1, 0.1), TOOL_DOWN_PITCH, IKStatus.NOT_FINITE, 'finite'),
    ((0.2, math.inf, 0.1), TOOL_DOWN_PITCH, IKStatus.NOT_FINITE, 'finite'),
    ((0.2, 0.1, 0.1), math.nan, IKStatus.NOT_FINITE, 'finite'),
])
def test_unreachable_targets_get_a_reason_not_angles(target, pitch, status, words):
    result = ik(target, ARM, pitch=pitch)
    assert result.status is status and not result.ok
    assert words in result.message
    assert result.solutions == ()
    with pytest.raises(ValueError, match='no IK solution'):
        result.best


def test_joint_limits_are_respected_and_reported():
    narrow = ARM.replace(lower=(-1.0, -1.5, -0.5, -3.0, -1.0), upper=(1.0, 0.5, 2.5, 3.0, 1.0))
    target = (0.25, 0.05, 0.05)
    result = ik(target, narrow)
    assert result.ok
    assert {s.branch for s in result.solutions} == {Branch.FRONT_UP}
    behind = ik((-0.25, 0.05, 0.05), narrow)   # needs the base turned beyond +-1 rad
    assert behind.status is IKStatus.JOINT_LIMITS and 'joint limits' in behind.message
    rolled = ik(target, narrow, roll=2.0)
    assert rolled.status is IKStatus.JOINT_LIMITS


def test_angles_are_moved_by_whole_turns_into_the_limits():
    shifted = ARM.replace(lower=(0.0,) * 5, upper=(2 * math.pi,) * 5)
    for q in random_joints(200, seed=8):
        result = ik(fk_position(q, ARM), shifted, pitch=q[1] + q[2] + q[3], roll=q[4])
        assert result.ok and result.solutions, result.message   # limits of a whole turn: all in
        for solution in result.solutions:
            assert np.all(solution.q >= 0.0) and np.all(solution.q <= 2 * math.pi)
            np.testing.assert_allclose(fk_position(solution.q, ARM), fk_position(q, ARM),
                                       atol=1e-9)


def test_a_malformed_seed_is_an_error():
    with pytest.raises(ValueError, match='seed must be 5 finite'):
        ik((0.25, 0.0, 0.05), ARM, seed=(0.0, 1.0))
    with pytest.raises(ValueError, match='seed must be 5 finite'):
        ik((0.25, 0.0, 0.05), ARM, seed=(0.0, 1.0, math.nan, 0.0, 0.0))


# --- batched inverse kinematics -----------------------------------------------------------------

def mixed_targets(count, seed):
    """Reachable, unreachable, in-cylinder and non-finite targets, shuffled."""
    rng = np.random.default_rng(seed)
    targets = rng.uniform(-0.6, 0.6, (count, 3))
    targets[::11] = [0.01, 0.0, 0.1]
    targets[::13, 2] = np.nan
    targets[::17, 0] = np.inf
    return targets


@pytest.mark.parametrize('pitch', [TOOL_DOWN_PITCH, -0.7])
def test_batched_ik_equals_scalar_ik(pitch):
    targets = mixed_targets(2 * kinematics.CHUNK_ROWS + 5, seed=9)
    rolls = np.random.default_rng(10).uniform(-np.pi, np.pi, len(targets))
    batch = ik_batch(targets, ARM, pitch=pitch, roll=rolls)
    assert set(np.unique(batch.status)) == set(IKStatus) - {IKStatus.JOINT_LIMITS}
    for index in np.random.default_rng(11).choice(len(targets), 1500, replace=False):
        single = ik(targets[index], ARM, pitch=pitch, roll=rolls[index])
        assert batch.status[index] == single.status
        rows = batch.solutions[index][batch.valid[index]]
        assert [s.branch for s in single.solutions] == list(np.flatnonzero(batch.valid[index]))
        np.testing.assert_allclose(rows, np.reshape([s.q for s in single.solutions], (-1, 5)),
                                   rtol=0, atol=1e-12)
        if single.ok:
            np.testing.assert_allclose(batch.best()[index], single.best, rtol=0, atol=1e-12)
        else:
            assert np.isnan(batch.best()[index]).all()


def test_batched_ik_round_trip_and_limit_status():
    targets, q = reachable_targets(TOOL_DOWN_PITCH, CASES, seed=12)
    batch = ik_batch(targets, ARM)
    assert batch.ok.all()
    reached = fk_base_to_tool_batch(batch.solutions[batch.valid], ARM)[:, :3, 3]
    np.testing.assert_allclose(reached, np.repeat(targets, batch.valid.sum(axis=1), axis=0),
                               rtol=0, atol=POSITION_TOL)
    narrow = ARM.replace(lower=(-1.0,) * 5, upper=(1.0,) * 5)
    limited = ik_batch(targets, narrow)
    for index in range(0, CASES, 10):
        assert limited.status[index] == ik(targets[index], narrow).status
    assert (limited.status == IKStatus.JOINT_LIMITS).any()


def test_batched_ik_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        ik_batch(np.zeros(3), ARM)
    with pytest.raises(ValueError, match='pitch must be a scalar or shape'):
        ik_batch(np.zeros((4, 3)), ARM, pitch=np.zeros(3))
