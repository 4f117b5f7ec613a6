"""
The rigid-body model against references that share no code with it, and its parameter checks.

The references write the chain ``Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) .
Dy(d1)Dz(d2)Dx(l3)Rx(q4)`` out here in plain numpy: link frames, centres of mass, gravity
torques as lever arm x weight on each joint axis, and kinetic energy from the links' COM and
angular velocities (central differences of those frames along the motion).
"""

import math

from arm_kinematics.core.config import ConfigError, default_config, load_parameter_file
from arm_kinematics.core.inertials import ArmInertials, load_inertials, nominal_inertials
from arm_kinematics.core.kinematics import fk_base_to_tool
from arm_kinematics.dynamics.rigid_body import (
    build_model, default_truth_path, format_inertials, GRAVITY_M_S2, load_true_inertials,
    RigidBodyArm, TRUTH_PREFIX)
from arm_kinematics.dynamics.simulation import ArmSimulation
import numpy as np
import pinocchio as pin
import pytest

ARM = default_config()
NAMES = ARM.joint_names
INERTIALS = nominal_inertials()
MODEL = RigidBodyArm(ARM, INERTIALS)
BASE_YAW, SHOULDER, ELBOW, WRIST_PITCH, WRIST_ROLL = range(5)
# An arm whose joints turn freely (no hard stop within reach of a 10 s run).
FREE_ARM = ARM.replace(lower=(-1e3,) * 5, upper=(1e3,) * 5)
# doc/derivation.md's shoulder figures (seed Q3), at its hold pose: the shoulder horizontal, every
# other joint at 0 and held still.
HOLD_POSE = np.zeros(5)
DERIVATION = {'holding torque': 0.882, 'damping': 0.079994, 'inertia': 0.052051}
DERIVATION_TOLERANCE = 0.005          # relative, the 0.5 %
GRAVITY = np.array([0.0, 0.0, -GRAVITY_M_S2])   # [m/s^2] in base_link
DIFFERENCE_STEP = 1e-6                # central-difference step along the motion [s]
# Energy of semi-implicit Euler: its error is O(h) (first order). Measured over 10 s from the
# state below, frictionless: 0.0120 J at 1 kHz, 0.0052 J at 2 kHz (of 0.778 J); the bound
# allows about twice that, and the error must shrink with h.
ENERGY_TOLERANCE_J_PER_S = 20.0       # |E - E0| <= this x h [J]: 0.02 J at 1 kHz
START_Q = np.array([0.2, -0.3, 0.8, -0.5, 0.4])        # [rad], away from the limits
START_QD = np.array([1.0, -0.5, 1.5, 2.0, -3.0])       # [rad/s]


# --- the chain, written out independently of the core ---------------------------------------

def translation(x, y, z):
    matrix = np.eye(4)
    matrix[:3, 3] = (x, y, z)
    return matrix


def rotation(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    matrix = np.eye(4)
    i, j = {'x': (1, 2), 'y': (2, 0), 'z': (0, 1)}[axis]
    matrix[i, i], matrix[i, j], matrix[j, i], matrix[j, j] = c, -s, s, c
    return matrix


AXES = ('z', 'y', 'y', 'y', 'x')


def link_frames(q, arm=ARM):
    """Return T_base_link (4, 4) of each moving link: the frame just after its joint turns."""
    frames, pose = [], np.eye(4)
    offsets = (translation(0, 0, arm.l0), np.eye(4), translation(arm.l1, 0, 0),
               translation(0, arm.d1, 0) @ translation(arm.l2, 0, 0),
               translation(0, arm.d1, 0) @ translation(0, 0, arm.d2) @ translation(arm.l3, 0, 0))
    for offset, axis, angle in zip(offsets, AXES, q):
        pose = pose @ offset @ rotation(axis, angle)
        frames.append(pose)
    return frames


def joint_axes(frames):
    """Return (origin (3,), unit axis (3,)) of each joint in base_link."""
    column = {'x': 0, 'y': 1, 'z': 2}
    return [(f[:3, 3], f[:3, column[a]]) for f, a in zip(frames, AXES)]


def centres_of_mass(frames, inertials=INERTIALS):
    return [f[:3, :3] @ np.array(c) + f[:3, 3] for f, c in zip(frames, inertials.com)]


def reference_gravity(q, inertials=INERTIALS):
    """Return the holding torque per joint: minus the moment of the weights beyond it."""
    frames = link_frames(q)
    coms = centres_of_mass(frames, inertials)
    torque = np.zeros(5)
    for i, (origin, axis) in enumerate(joint_axes(frames)):
        for k in range(i, 5):
            weight = inertials.mass[k] * GRAVITY
            torque[i] -= axis @ np.cross(coms[k] - origin, weight)
    return torque


def reference_energy(q, qd, inertials=INERTIALS):
    """Kinetic (links from COM and angular velocities, plus rotors) + potential energy [J]."""
    h = DIFFERENCE_STEP
    ahead, behind = link_frames(q + h * qd), link_frames(q - h * qd)
    frames = link_frames(q)
    coms = centres_of_mass(frames, inertials)
    ahead_coms, behind_coms = centres_of_mass(ahead, inertials), centres_of_mass(behind,
                                                                                 inertials)
    kinetic = 0.5 * float(np.dot(inertials.armature, qd * qd))
    potential = 0.0
    for k in range(5):
        velocity = (ahead_coms[k] - behind_coms[k]) / (2 * h)
        spin = (ahead[k][:3, :3] - behind[k][:3, :3]) / (2 * h) @ frames[k][:3, :3].T
        omega = np.array((spin[2, 1] - spin[1, 2], spin[0, 2] - spin[2, 0],
                          spin[1, 0] - spin[0, 1])) / 2
        rotation_matrix = frames[k][:3, :3]
        inertia = rotation_matrix @ inertials.inertia_matrix(k) @ rotation_matrix.T
        kinetic += 0.5 * inertials.mass[k] * velocity @ velocity + 0.5 * omega @ inertia @ omega
        potential -= inertials.mass[k] * GRAVITY @ coms[k]
    return kinetic + potential


def random_inertials(rng):
    """
    Return plausible random inertials.

    Positive masses, rotated principal moments obeying the triangle inequality, COMs anywhere
    near the link.
    """
    inertia = []
    for _ in range(5):
        moments = np.sort(rng.uniform(1e-5, 1e-3, 3))
        moments[2] = min(moments[2], moments[0] + moments[1])
        basis, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        matrix = basis @ np.diag(moments) @ basis.T
        inertia.append(tuple(matrix[i, j] for i, j in
                             ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))))
    return ArmInertials(NAMES, tuple(rng.uniform(0.02, 0.5, 5)),
                        tuple(map(tuple, rng.uniform(-0.1, 0.2, (5, 3)))), tuple(inertia),
                        tuple(rng.uniform(0.0, 0.02, 5)), tuple(rng.uniform(0.0, 0.1, 5)),
                        tuple(rng.uniform(0.0, 0.05, 5)))


# --- the model ------------------------------------------------------------------------------

def test_pinocchios_tool_frame_is_our_fk():
    for q in np.random.default_rng(0).uniform(-np.pi, np.pi, (300, 5)):
        np.testing.assert_allclose(MODEL.tool_pose(q), fk_base_to_tool(q, ARM), rtol=0,
                                   atol=1e-14)


def test_the_reference_chain_is_our_fk():
    """The test's own chain is the core's FK (so the references below mean this arm)."""
    for q in np.random.default_rng(1).uniform(-np.pi, np.pi, (50, 5)):
        np.testing.assert_allclose(link_frames(q)[-1], fk_base_to_tool(q, ARM), atol=1e-14)


@pytest.mark.parametrize('seed', [2, 3])
def test_gravity_torque_is_the_weights_moment_about_each_axis(seed):
    rng = np.random.default_rng(seed)
    inertials = INERTIALS if seed == 2 else random_inertials(rng)
    model = RigidBodyArm(ARM, inertials)
    for q in rng.uniform(-np.pi, np.pi, (200, 5)):
        np.testing.assert_allclose(model.gravity(q), reference_gravity(q, inertials),
                                   rtol=0, atol=1e-12)


def test_kinetic_and_potential_energy_match_the_independent_reference():
    rng = np.random.default_rng(4)
    inertials = random_inertials(rng)
    model = RigidBodyArm(ARM, inertials)
    for q, qd in zip(rng.uniform(-np.pi, np.pi, (50, 5)), rng.uniform(-3, 3, (50, 5))):
        expected = reference_energy(q, qd, inertials)
        actual = model.kinetic_energy(q, qd) + model.potential_energy(q)
        assert actual == pytest.approx(expected, abs=1e-8)


def test_the_mass_matrix_is_symmetric_positive_definite_and_holds_the_armature():
    rng = np.random.default_rng(5)
    for inertials in (INERTIALS, random_inertials(rng)):
        model = RigidBodyArm(ARM, inertials)
        bare = RigidBodyArm(ARM, inertials.replace(armature=(0.0,) * 5))
        for q in rng.uniform(-np.pi, np.pi, (200, 5)):
            mass = model.mass_matrix(q)
            np.testing.assert_array_equal(mass, mass.T)
            assert np.linalg.eigvalsh(mass)[0] > 0.0
            np.testing.assert_allclose(mass - bare.mass_matrix(q), np.diag(inertials.armature),
                                       atol=1e-15)
            np.testing.assert_allclose(model.inverse_mass_matrix(q) @ mass, np.eye(5),
                                       atol=1e-9)


def test_inverse_and_forward_dynamics_agree_and_leave_friction_out():
    rng = np.random.default_rng(6)
    model = RigidBodyArm(ARM, random_inertials(rng))
    for _ in range(100):
        q, qd, qdd = rng.uniform(-3, 3, (3, 5))
        tau = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau), qdd, atol=1e-9)
        np.testing.assert_allclose(tau, model.mass_matrix(q) @ qdd
                                   + model.nonlinear_effects(q, qd), atol=1e-12)
        np.testing.assert_allclose(model.friction(qd), np.array(model.inertials.damping) * qd
                                   + np.array(model.inertials.friction) * np.sign(qd))


def test_the_derivations_shoulder_figures_at_the_documented_pose():
    figures = MODEL.joint_figures(HOLD_POSE)
    measured = {'holding torque': -figures.holding_torque[SHOULDER],
                'damping': figures.damping[SHOULDER], 'inertia': figures.inertia[SHOULDER]}
    for name, value in DERIVATION.items():
        assert value == pytest.approx(measured[name], rel=DERIVATION_TOLERANCE), name
        assert value == pytest.approx(measured[name], rel=1e-8), name      # and, in fact, exact
    assert figures.holding_torque[SHOULDER] < 0.0      # it holds a link that would tip down


def test_each_joint_alone_is_exactly_the_derivations_per_joint_model():
    """The per-joint model is the rigid body's special case: one joint moving, the rest held."""
    rng = np.random.default_rng(7)
    for inertials in (INERTIALS, random_inertials(rng)):
        model = RigidBodyArm(ARM, inertials)
        for pose in (HOLD_POSE, rng.uniform(-np.pi, np.pi, 5)):
            per_joint = model.per_joint_equivalent(pose)
            for joint in range(5):
                for angle in rng.uniform(-np.pi, np.pi, 20):
                    q = np.array(pose, dtype=float)
                    q[joint] = angle
                    weights = reference_gravity(q, inertials)[joint]     # plain numpy
                    assert per_joint.gravity(q)[joint] == pytest.approx(weights, abs=1e-12)
                    assert model.mass_matrix(q)[joint, joint] == pytest.approx(
                        per_joint.inertia[joint], abs=1e-14)
            assert per_joint.damping == inertials.damping
    shoulder = MODEL.per_joint_equivalent()
    assert shoulder.gravity_cos[SHOULDER] == pytest.approx(-DERIVATION['holding torque'], rel=1e-8)
    assert shoulder.inertia[SHOULDER] == pytest.approx(DERIVATION['inertia'], rel=1e-8)


def test_every_moving_link_has_mass_and_a_physical_inertia():
    for index in range(5):
        assert INERTIALS.mass[index] > 0.0
        moments = np.linalg.eigvalsh(INERTIALS.inertia_matrix(index))
        assert moments[0] > 0.0 and moments[0] + moments[1] >= moments[2]


def test_the_shoulders_holding_torque_changes_when_the_elbow_folds():
    straight = MODEL.gravity(np.zeros(5))
    folded = MODEL.gravity(np.array([0.0, 0.0, 1.2, 0.0, 0.0]))
    assert abs(folded[SHOULDER] - straight[SHOULDER]) > 0.1
    np.testing.assert_allclose(folded, reference_gravity([0.0, 0.0, 1.2, 0.0, 0.0]), atol=1e-12)


def test_accelerating_the_elbow_loads_the_shoulder():
    q, still = np.array([0.0, 0.3, 0.6, -0.2, 0.0]), np.zeros(5)
    elbow = np.zeros(5)
    elbow[ELBOW] = 10.0                                     # [rad/s^2]
    load = MODEL.inverse_dynamics(q, still, elbow) - MODEL.gravity(q)
    assert abs(load[SHOULDER]) > 0.02                       # [N m]
    assert load[SHOULDER] == pytest.approx(MODEL.mass_matrix(q)[SHOULDER, ELBOW] * 10.0)


def test_with_zero_torque_the_arm_falls_towards_positive_shoulder_angles():
    sim = ArmSimulation(ARM, inertials=INERTIALS)
    sim.command_efforts(np.zeros(5))
    sim.run_for(0.05)
    assert sim.q[SHOULDER] > 0.005 and sim.qd[SHOULDER] > 0.0


def test_the_packaged_truth_is_the_nominal_arm():
    assert load_true_inertials() == INERTIALS
    params = load_parameter_file(default_truth_path(), node_key='mock_hardware')
    assert ArmInertials.from_parameters(params, TRUTH_PREFIX, NAMES) == INERTIALS


def test_parameters_round_trip_with_and_without_a_prefix():
    inertials = random_inertials(np.random.default_rng(7))
    for prefix in ('', TRUTH_PREFIX):
        params = inertials.to_parameters(prefix)
        assert all(len(values) == 5 for values in params.values())
        assert ArmInertials.from_parameters(params, prefix, NAMES) == inertials
    assert sorted(INERTIALS.to_parameters()) == sorted(
        ['inertial.' + k for k in ('mass', 'com_x', 'com_y', 'com_z', 'ixx', 'ixy', 'ixz',
                                   'iyy', 'iyz', 'izz')]
        + ['joint_dynamics.' + k for k in ('armature', 'damping', 'friction')])


def test_any_real_number_is_taken():
    params = INERTIALS.to_parameters()
    params['inertial.mass'] = [np.float32(0.3), np.float64(0.25), 1, 0.05, 0.03]
    inertials = ArmInertials.from_parameters(params, joint_names=NAMES)
    assert inertials.mass[2] == 1.0 and isinstance(inertials.mass[0], float)


def bad(prefix_key, index, value):
    params = INERTIALS.to_parameters()
    params[prefix_key] = list(params[prefix_key])
    params[prefix_key][index] = value
    return params


@pytest.mark.parametrize('params, words', [
    (bad('inertial.mass', ELBOW, 0.0), 'inertial.mass of elbow_link must be > 0 kg'),
    (bad('inertial.mass', SHOULDER, -0.2), 'inertial.mass of shoulder_link must be > 0 kg'),
    (bad('inertial.mass', WRIST_ROLL, math.nan), 'inertial.mass of wrist_roll_link must be a '
     'finite number'),
    (bad('inertial.com_y', BASE_YAW, math.inf), 'inertial.com of base_yaw_link must be a finite'),
    (bad('inertial.ixx', WRIST_PITCH, -1e-5), 'inertia of wrist_pitch_link is not positive '
     'definite'),
    (bad('inertial.ixy', ELBOW, 1e-3), 'inertia of elbow_link is not positive definite'),
    (bad('inertial.izz', SHOULDER, 5e-3), 'inertia of shoulder_link breaks the triangle '
     'inequality'),
    (bad('inertial.iyy', BASE_YAW, '1e-4'), 'base_yaw_link must be a finite number'),
    (bad('joint_dynamics.friction', ELBOW, -0.01), 'joint_dynamics.friction of elbow must be '
     '>= 0'),
    (bad('joint_dynamics.damping', WRIST_ROLL, -1.0), 'joint_dynamics.damping of wrist_roll '
     'must be >= 0'),
    (bad('joint_dynamics.armature', SHOULDER, -1e-3), 'joint_dynamics.armature of shoulder '
     'must be >= 0'),
    ({**INERTIALS.to_parameters(), 'inertial.com_z': [0.0] * 4}, 'inertial.com_z needs 5 '
     'values'),
    ({**INERTIALS.to_parameters(), 'inertial.mass': 0.3}, 'inertial.mass must be a list'),
])
def test_bad_inertials_are_refused_naming_the_link_and_property(params, words):
    with pytest.raises(ConfigError, match=words):
        ArmInertials.from_parameters(params, joint_names=NAMES)


def test_missing_parameters_and_files_are_named(tmp_path):
    params = INERTIALS.to_parameters()
    del params['joint_dynamics.armature'], params['inertial.ixz']
    with pytest.raises(ConfigError, match='missing parameter.*inertial.ixz.*'
                                          'joint_dynamics.armature'):
        ArmInertials.from_parameters(params, joint_names=NAMES)
    with pytest.raises(ConfigError, match='joint_names'):
        ArmInertials.from_parameters(INERTIALS.to_parameters())
    other = tmp_path / 'other.yaml'
    other.write_text('some_node:\n  ros__parameters:\n    x: 1.0\n')
    with pytest.raises(ConfigError, match="no 'mock_hardware: ros__parameters:'"):
        load_true_inertials(other)
    partial = tmp_path / 'partial.yaml'
    partial.write_text('/**:\n  ros__parameters:\n    inertial:\n      mass: [1.0]\n')
    with pytest.raises(ConfigError, match='partial.yaml: missing parameter'):
        load_inertials(partial)


def test_the_model_is_built_for_the_arms_joints_only():
    other = ARM.replace(joint_names=('a', 'b', 'c', 'd', 'e'))
    with pytest.raises(ConfigError, match='inertials are for joints'):
        build_model(other, INERTIALS)
    model = build_model(ARM, INERTIALS)
    assert list(model.names)[1:] == list(NAMES)
    assert model.gravity.linear.tolist() == [0.0, 0.0, -GRAVITY_M_S2]
    np.testing.assert_array_equal(model.armature, INERTIALS.armature)
    assert all(model.existFrame(name) for name in INERTIALS.link_names + ('tool0',))
    assert isinstance(model, pin.Model)


def test_the_inertial_table_names_every_link():
    text = format_inertials(INERTIALS)
    assert all(link in text for link in INERTIALS.link_names)
    assert '0.0916330275' in text and '0.079994' in text


# --- energy in the simulation ---------------------------------------------------------------

def frictionless_run(rate):
    inertials = INERTIALS.replace(damping=(0.0,) * 5, friction=(0.0,) * 5)
    sim = ArmSimulation(FREE_ARM, physics_rate=rate, inertials=inertials)
    sim.set_state(START_Q, START_QD)
    sim.command_efforts(np.zeros(5))
    energies = []
    steps = int(rate / 100)
    for _ in range(1001):                      # 10 s, every 10 ms
        energies.append(reference_energy(sim.q, sim.qd, inertials))
        sim.step(steps)
    return np.array(energies)


def test_without_friction_or_torque_energy_is_conserved_to_the_integrators_order():
    drift = {}
    for rate in (1000.0, 2000.0):
        energies = frictionless_run(rate)
        drift[rate] = np.max(np.abs(energies - energies[0]))
        assert drift[rate] <= ENERGY_TOLERANCE_J_PER_S / rate, (rate, drift[rate])
    assert drift[1000.0] / drift[2000.0] > 1.5          # first order: halving h halves it


def test_with_friction_energy_never_increases():
    inertials = INERTIALS.replace(friction=(0.01, 0.02, 0.01, 0.005, 0.002))
    sim = ArmSimulation(FREE_ARM, inertials=inertials)
    sim.set_state(START_Q, START_QD)
    sim.command_efforts(np.zeros(5))
    energies = []
    for _ in range(5000):
        energies.append(reference_energy(sim.q, sim.qd, inertials))
        sim.step()
    energies = np.array(energies)
    assert np.max(np.diff(energies)) <= 1e-9            # [J]: rounding of the reference
    assert energies[-1] < energies[0] - 0.5
