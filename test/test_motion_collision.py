"""
Collision geometry and the collision model, against capsule distances computed by hand.

The references (test/motion_reference.py) share no code with the package: doc/derivation.md's
literal chain for the bodies' segments, Ericson's segment-segment distance for the capsules.
"""

import io
import math
import xml.etree.ElementTree as ElementTree

from arm_kinematics.core.collision_geometry import (
    Box, CollisionConfig, GROUND, load_collision_config, nominal_collision)
from arm_kinematics.core.config import ConfigError, default_config, default_config_path
from arm_kinematics.core.kinematics import ik
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.motion.collision import CollisionModel, ik_collision_free
from arm_kinematics.motion.status import MotionStatus
from motion_reference import arm_segments, segment_distance
import numpy as np
import pinocchio as pin
import pytest
import yaml
import yourdfpy

ARM = default_config()
GEOMETRY = {k: getattr(ARM, k) for k in ('l0', 'l1', 'l2', 'l3', 'd1', 'd2')}
COLLISION = nominal_collision()
RADIUS = {'base_link': COLLISION.base_radius, 'shoulder_link': COLLISION.link_radius[1],
          'elbow_link': COLLISION.link_radius[2], 'wrist_pitch_link': COLLISION.link_radius[3]}
# coal's distances between capsules and the half space are closed form; overlaps come from
# its EPA, which is accurate to a fraction of a millimetre.
GAP_TOLERANCE_M = 1e-6
OVERLAP_TOLERANCE_M = 1e-4


def hand_distance(segments, first, second, ground_z=0.0):
    """Signed distance of two bodies [m] by hand: segment gap minus radii, or height above z."""
    if GROUND in (first, second):
        body = second if first == GROUND else first
        start, end = segments[body]
        return min(start[2], end[2]) - RADIUS[body] - ground_z
    return (segment_distance(*segments[first], *segments[second])
            - RADIUS[first] - RADIUS[second])


def test_the_packaged_collision_config_holds_the_documented_bodies():
    assert COLLISION.ground_z == 0.0 and COLLISION.boxes == ()
    assert ('base_link', 'shoulder_link') in COLLISION.disabled_pairs
    assert ('base_link', 'ground') in COLLISION.disabled_pairs


def test_pairs_are_every_moving_pair_but_the_disabled_ones():
    model = CollisionModel(ARM)
    pairs = {tuple(sorted(p)) for p in model.pairs}
    assert not pairs & set(COLLISION.disabled_pairs)
    assert pairs == {('base_link', 'elbow_link'), ('base_link', 'wrist_pitch_link'),
                     ('shoulder_link', 'wrist_pitch_link'), ('ground', 'shoulder_link'),
                     ('elbow_link', 'ground'), ('ground', 'wrist_pitch_link')}


def test_distances_agree_with_capsule_distances_by_hand():
    model = CollisionModel(ARM)
    rng = np.random.default_rng(7)
    overlaps = gaps = 0
    for q in rng.uniform(-np.pi, np.pi, (400, 5)):
        segments = arm_segments(q, GEOMETRY)
        distances = model.distances(q)
        for (first, second), distance in zip(model.pairs, distances):
            expected = hand_distance(segments, first, second)
            tolerance = GAP_TOLERANCE_M if expected > 0.0 else OVERLAP_TOLERANCE_M
            assert distance == pytest.approx(expected, abs=tolerance), (q, first, second)
            overlaps += expected < 0.0
            gaps += expected > 0.0
        contact = model.collides(q)
        colliding = [p for p, d in zip(model.pairs, distances) if d < 0.0]
        if min(abs(d) for d in distances) > OVERLAP_TOLERANCE_M:
            assert (contact is None) == (not colliding)
            if contact is not None:
                assert (contact.first, contact.second) in colliding and contact.colliding
    assert overlaps > 100 and gaps > 100      # both sides were tried


def test_the_closest_pair_is_the_smallest_hand_distance():
    model = CollisionModel(ARM)
    q = np.array([0.0, -0.3, 2.4, 0.5, 0.0])
    segments = arm_segments(q, GEOMETRY)
    contact = model.closest(q)
    expected = min(hand_distance(segments, *pair) for pair in model.pairs)
    assert contact.distance == pytest.approx(expected, abs=OVERLAP_TOLERANCE_M)


def write_boxes(tmp_path, boxes, ground_z=None):
    environment = {'boxes': [name for name, _ in boxes]}
    environment.update(dict(boxes))
    if ground_z is not None:
        environment['ground_z'] = ground_z
    path = tmp_path / 'boxes.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'environment': environment}}}))
    return path


def test_a_box_from_a_parameter_file_is_an_obstacle(tmp_path):
    path = write_boxes(tmp_path, [('table', {'center': [0.3, 0.0, 0.025], 'size': [0.2, 0.4, 0.05],
                                             'yaw': 0.3})])
    collision = load_collision_config(boxes_path=path)
    assert collision.boxes == (Box('table', (0.3, 0.0, 0.025), (0.2, 0.4, 0.05), 0.3),)
    model = CollisionModel(ARM, collision)
    assert ('shoulder_link', 'table') in model.pairs and ('ground', 'table') not in model.pairs
    # Tool straight down, 9 cm above the base plate: the wrist's cap reaches below the table's
    # top (5 cm) only when lower than 6.5 cm.
    above = ik_collision_free((0.3, 0.0, 0.09), model)
    assert above.ok
    into = ik_collision_free((0.3, 0.0, 0.06), model)
    assert into.status is MotionStatus.COLLISION and 'table' in into.message
    assert ik_collision_free((0.3, 0.0, 0.06), CollisionModel(ARM)).ok


def test_the_ground_plane_height_is_configurable(tmp_path):
    raised = load_collision_config(boxes_path=write_boxes(tmp_path, [], ground_z=0.05))
    assert raised.ground_z == 0.05
    model = CollisionModel(ARM, raised)
    q = ik((0.3, 0.0, 0.06), ARM).best
    assert model.collides(q).second == GROUND or model.collides(q).first == GROUND
    assert CollisionModel(ARM).collides(q) is None


def test_a_box_file_without_a_center_is_refused_naming_the_box(tmp_path):
    path = write_boxes(tmp_path, [('table', {'size': [0.2, 0.4, 0.05]})])
    with pytest.raises(ConfigError, match="box 'table' .*has no environment.table.center"):
        load_collision_config(boxes_path=path)


def test_ik_layer_drops_colliding_branches_and_keeps_the_order():
    model = CollisionModel(ARM)
    target = (0.3, 0.0, 0.1)
    every = ik(target, ARM)
    free = ik_collision_free(target, model)
    assert free.ok and len(every.solutions) == len(free.solutions) + len(free.refused)
    assert free.refused, 'this target has a colliding branch (elbow down into the ground)'
    assert [s.branch for s in free.solutions] == [
        s.branch for s in every.solutions if model.collides(s.q) is None]
    for solution, contact in free.refused:
        segments = arm_segments(solution.q, GEOMETRY)
        assert hand_distance(segments, contact.first, contact.second) < 0.0


def test_a_target_below_the_ground_is_refused_naming_the_ground():
    answer = ik_collision_free((0.3, 0.0, -0.05), CollisionModel(ARM))
    assert answer.status is MotionStatus.COLLISION == 7
    assert 'ground' in answer.message and not answer.solutions
    with pytest.raises(ValueError, match='no collision-free IK solution'):
        answer.best


def free_by_hand(q):
    """Return True when every checked pair of bodies is apart at q, by the hand distances."""
    segments = arm_segments(q, GEOMETRY)
    return all(hand_distance(segments, *pair) > 0.0 for pair in CollisionModel(ARM).pairs)


# Near the base, tool down: ik()'s first branch (front, elbow up) puts the wrist into the
# column; the back branch, elbow up, is free.
BESIDE_THE_BASE = (0.0, -0.05, 0.05)


def test_the_first_free_branch_is_picked_when_the_preferred_one_collides():
    model = CollisionModel(ARM)
    every = ik(BESIDE_THE_BASE, ARM)
    assert not free_by_hand(every.best)
    free = ik_collision_free(BESIDE_THE_BASE, model)
    assert free.ok and free_by_hand(free.best)
    assert free.refused[0][0].branch is every.solutions[0].branch
    # all_branches=False stops at that first free branch, with the same answer.
    first = ik_collision_free(BESIDE_THE_BASE, model, all_branches=False)
    assert [s.branch for s in first.solutions] == [free.solutions[0].branch]
    np.testing.assert_array_equal(first.best, free.best)


def test_a_seed_beside_a_colliding_branch_gets_the_nearest_free_one():
    model = CollisionModel(ARM)
    target = (0.25, 0.05, 0.05)
    colliding = [s for s in ik(target, ARM).solutions if not free_by_hand(s.q)]
    assert colliding, 'elbow down into the ground'
    seed = colliding[0].q + 0.01
    free = ik_collision_free(target, model, seed=seed)
    nearest = min((s.q for s in ik(target, ARM).solutions if free_by_hand(s.q)),
                  key=lambda q: float(np.sum((q - seed) ** 2)))
    np.testing.assert_array_equal(free.best, nearest)
    assert ik_collision_free(target, model, seed=seed, all_branches=False).best.tolist() == (
        nearest.tolist())


def test_a_pose_whose_preferred_branch_collides_gets_a_free_one_at_the_same_orientation():
    from arm_kinematics.core.kinematics import fk_base_to_tool, ik_pose, ik_pose_candidates
    from arm_kinematics.motion.collision import ik_pose_collision_free

    model = CollisionModel(ARM)
    pose = fk_base_to_tool(ik(BESIDE_THE_BASE, ARM).best, ARM)
    plain = ik_pose(pose[:3, 3], pose[:3, :3], ARM)
    assert not free_by_hand(plain.ik.best)
    # Tool straight down: the front and back facing tie (the yaw turns into the roll).
    candidates = ik_pose_candidates(pose[:3, 3], pose[:3, :3], ARM)
    assert len(candidates) == 2      # ik_pose answers the first
    assert (candidates[0].pitch, candidates[0].roll) == (plain.pitch, plain.roll)
    np.testing.assert_array_equal(candidates[0].ik.best, plain.ik.best)
    answer = ik_pose_collision_free(pose[:3, 3], pose[:3, :3], model)
    assert answer.ik.ok and all(free_by_hand(s.q) for s in answer.ik.solutions)
    assert answer.orientation_error < 1e-12
    np.testing.assert_allclose(fk_base_to_tool(answer.ik.best, ARM), pose, atol=1e-12)
    np.testing.assert_allclose(answer.reached_position, pose[:3, 3], atol=1e-12)
    # Every solution there collides (under the ground): COLLISION naming the pair.
    under = pose.copy()
    under[2, 3] = -0.05
    refused = ik_pose_collision_free(under[:3, 3], under[:3, :3], model)
    assert refused.ik.status is MotionStatus.COLLISION and 'ground' in refused.ik.message
    assert refused.reached_position is None
    far = ik_pose_collision_free((2.0, 0.0, 0.1), pose[:3, :3], model)
    assert far.ik.status is MotionStatus.OUT_OF_REACH
    with pytest.raises(ValueError, match='zero'):
        ik_pose_collision_free(pose[:3, 3], (0.0, 0.0, 0.0, 0.0), model)


def test_ik_failures_keep_their_code():
    model = CollisionModel(ARM)
    assert ik_collision_free((2.0, 0.0, 0.1), model).status is MotionStatus.OUT_OF_REACH
    assert ik_collision_free((math.nan, 0.0, 0.1), model).status is MotionStatus.NOT_FINITE
    assert MotionStatus.PATH_INFEASIBLE == 8


@pytest.mark.parametrize('change, words', [
    ({'disabled_pairs': (('base_link', 'nothing'),)}, "disabled_pairs names 'nothing'"),
    ({'boxes': (Box('base_link', (0, 0, 0), (1, 1, 1)),)}, 'takes the name of a body'),
])
def test_bad_names_are_refused(change, words):
    collision = CollisionConfig(**{**COLLISION.__dict__, **change})
    with pytest.raises(ConfigError, match=words):
        CollisionModel(ARM, collision)


@pytest.mark.parametrize('params, words', [
    ({'collision.link_radius': [0.1] * 4}, 'link_radius needs 5 values'),
    ({'collision.base_radius': -0.1}, 'base_radius must hold finite lengths'),
    ({'collision.disabled_pairs': ['base_link']}, "holds 'body body' strings"),
    ({'environment.boxes': ['t'], 'environment.t.center': [0, 0, 0],
      'environment.t.size': [1, 0, 1]}, 'size must be > 0'),
    ({'environment.boxes': ['t'], 'environment.t.center': [0, 0]}, 'center must be 3'),
    ({'environment.boxes': ['t'], 'environment.t.center': 0.5}, 'center must be 3'),
    # A box without its centre or size: missing from a file, None from ROS (declared unset).
    ({'environment.boxes': ['t'], 'environment.t.size': [1, 1, 1]},
     "box 't' .*has no environment.t.center"),
    ({'environment.boxes': ['t'], 'environment.t.center': [0, 0, 0],
      'environment.t.size': None}, "box 't' .*has no environment.t.size"),
])
def test_bad_collision_parameters_are_named(params, words):
    from arm_kinematics.core.config import load_parameter_file
    base = load_parameter_file(default_config_path())
    with pytest.raises(ConfigError, match=words):
        CollisionConfig.from_parameters({**base, **params})


# --- the URDF's <collision> ---------------------------------------------------------------

def test_urdf_collision_is_cylinders_between_spheres_on_the_hand_segments():
    urdf = arm_urdf(ARM)
    model = pin.buildModelFromXML(urdf)
    geometry = pin.buildGeomFromUrdfString(model, urdf, pin.GeometryType.COLLISION)
    data, geometry_data = model.createData(), pin.GeometryData(geometry)
    for q in np.random.default_rng(3).uniform(-np.pi, np.pi, (20, 5)):
        pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
        segments = arm_segments(q, GEOMETRY)
        shapes = {}
        for obj, placement in zip(geometry.geometryObjects, geometry_data.oMg):
            link = model.frames[obj.parentFrame].name
            shapes.setdefault(link, []).append((obj.geometry, placement))
        assert set(shapes) == set(segments)
        for link, (start, end) in segments.items():
            spheres = [p.translation for g, p in shapes[link] if isinstance(g, pin.coal.Sphere)]
            (cylinder, where), = [(g, p) for g, p in shapes[link]
                                  if isinstance(g, pin.coal.Cylinder)]
            np.testing.assert_allclose(sorted(map(tuple, spheres)),
                                       sorted([tuple(start), tuple(end)]), atol=1e-12)
            np.testing.assert_allclose(where.translation, 0.5 * (start + end), atol=1e-12)
            axis = (end - start) / np.linalg.norm(end - start)
            assert abs(where.rotation[:, 2] @ axis) == pytest.approx(1.0, abs=1e-12)
            assert 2 * cylinder.halfLength == pytest.approx(np.linalg.norm(end - start))
            assert cylinder.radius == RADIUS[link]


def test_yourdfpy_reads_the_collision_shapes():
    robot = yourdfpy.URDF.load(io.StringIO(arm_urdf(ARM)), load_collision_meshes=False)
    counts = {name: len(link.collisions) for name, link in robot.link_map.items()}
    assert counts['shoulder_link'] == 3 and counts['base_yaw_link'] == 0
    kinds = [c.geometry.cylinder is not None for c in robot.link_map['elbow_link'].collisions]
    assert sorted(kinds) == [False, False, True]


def test_urdf_radii_follow_the_given_collision_config():
    thicker = CollisionConfig(**{**COLLISION.__dict__, 'base_radius': 0.05})
    root = ElementTree.fromstring(arm_urdf(ARM, collision=thicker))
    radii = {c.get('radius') for c in root.iter('cylinder')}
    assert '0.05' in radii and arm_urdf(ARM) == arm_urdf(ARM, collision=COLLISION)
