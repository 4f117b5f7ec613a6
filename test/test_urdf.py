"""
The generated URDF against the core: its kinematics, and its dynamics in Pinocchio.

Walked joint by joint it gives the core's FK; loaded into Pinocchio (with the armature added,
which URDF cannot carry) it gives the rigid-body model's gravity and mass matrix.
"""

import xml.etree.ElementTree as ElementTree

from arm_kinematics.core.config import default_config
from arm_kinematics.core.inertials import ArmInertials, nominal_inertials
from arm_kinematics.core.kinematics import fk_base_to_tool
from arm_kinematics.core.names import BASE_FRAME, TOOL_FRAME
from arm_kinematics.core.urdf import arm_urdf
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
import numpy as np
import pinocchio as pin
import pytest

ARM = default_config()
INERTIALS = nominal_inertials()


def axis_rotation(axis, angle):
    """Homogeneous rotation about a unit axis (Rodrigues), independent of the core."""
    axis = np.asarray(axis, dtype=float)
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    matrix = np.eye(4)
    matrix[:3, :3] = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
    return matrix


def rpy_matrix(roll, pitch, yaw):
    return axis_rotation((0, 0, 1), yaw) @ axis_rotation((0, 1, 0), pitch) @ axis_rotation(
        (1, 0, 0), roll)


def urdf_fk(root, positions):
    """Walk from base_link to tool0 composing origin (xyz, rpy) then the joint's motion."""
    joints = {j.find('child').get('link'): j for j in root.findall('joint')}
    chain = []
    link = TOOL_FRAME
    while link != BASE_FRAME:
        joint = joints[link]
        chain.append(joint)
        link = joint.find('parent').get('link')
    pose = np.eye(4)
    for joint in reversed(chain):
        origin = joint.find('origin')
        offset = np.eye(4)
        offset[:3, 3] = [float(v) for v in origin.get('xyz').split()]
        pose = pose @ offset @ rpy_matrix(*[float(v) for v in origin.get('rpy').split()])
        if joint.get('type') == 'revolute':
            axis = [float(v) for v in joint.find('axis').get('xyz').split()]
            pose = pose @ axis_rotation(axis, positions[joint.get('name')])
    return pose


def test_urdf_walk_equals_core_fk():
    root = ElementTree.fromstring(arm_urdf(ARM))
    for q in np.random.default_rng(0).uniform(-np.pi, np.pi, (500, 5)):
        pose = urdf_fk(root, dict(zip(ARM.joint_names, q)))
        np.testing.assert_allclose(pose, fk_base_to_tool(q, ARM), rtol=0, atol=1e-14)


def test_urdf_joints_carry_the_configured_names_and_limits():
    root = ElementTree.fromstring(arm_urdf(ARM))
    revolute = [j for j in root.findall('joint') if j.get('type') == 'revolute']
    assert [j.get('name') for j in revolute] == list(ARM.joint_names)
    for index, joint in enumerate(revolute):
        limit = joint.find('limit')
        assert float(limit.get('lower')) == ARM.lower[index]
        assert float(limit.get('upper')) == ARM.upper[index]
        assert float(limit.get('effort')) == ARM.effort[index]
        assert float(limit.get('velocity')) == ARM.velocity[index]
    links = {link.get('name') for link in root.findall('link')}
    assert {BASE_FRAME, TOOL_FRAME} <= links
    assert len(links) == len(root.findall('joint')) + 1   # a tree: one parent per link


def other_inertials():
    """Inertials unlike the nominal ones: products of inertia, friction, every COM offset."""
    return ArmInertials(
        ARM.joint_names, (0.4, 0.3, 0.2, 0.1, 0.05),
        ((0.01, -0.02, 0.03), (0.1, 0.01, -0.01), (0.08, 0.02, 0.005), (0.03, -0.01, 0.02),
         (0.01, 0.005, -0.004)),
        ((2e-4, 1e-5, -2e-5, 3e-4, 1e-5, 2.5e-4), (2e-4, 2e-6, 0.0, 1.2e-3, -1e-5, 1.1e-3),
         (3e-5, 0.0, 1e-6, 4e-4, 0.0, 4e-4), (1.5e-5, 1e-6, 0.0, 3e-5, 0.0, 3e-5),
         (5e-6, 0.0, 0.0, 6e-6, 1e-7, 6e-6)),
        (0.02, 0.03, 0.01, 0.004, 0.002), (0.05, 0.09, 0.03, 0.02, 0.01),
        (0.01, 0.02, 0.015, 0.003, 0.001))


@pytest.mark.parametrize('inertials', [INERTIALS, other_inertials()])
def test_urdf_in_pinocchio_gives_the_models_gravity_and_mass_matrix(inertials):
    """Two independent paths: Pinocchio's URDF parser, and our model built joint by joint."""
    model = pin.buildModelFromXML(arm_urdf(ARM, inertials))
    model.armature = np.array(inertials.armature)       # URDF has no armature element
    data = model.createData()
    ours = RigidBodyArm(ARM, inertials)
    assert list(model.names)[1:] == list(ARM.joint_names)
    np.testing.assert_allclose(model.damping, inertials.damping)
    np.testing.assert_allclose(model.friction, inertials.friction)
    for q in np.random.default_rng(1).uniform(-np.pi, np.pi, (300, 5)):
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q),
                                   ours.gravity(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(pin.crba(model, data, q), ours.mass_matrix(q), rtol=0,
                                   atol=1e-12)


def test_every_moving_link_has_an_inertial_and_every_joint_its_dynamics():
    root = ElementTree.fromstring(arm_urdf(ARM))
    links = {link.get('name'): link for link in root.findall('link')}
    assert links[BASE_FRAME].find('inertial') is None        # KDL warns on a root inertia
    for index, link_name in enumerate(INERTIALS.link_names):
        inertial = links[link_name].find('inertial')
        assert float(inertial.find('mass').get('value')) == INERTIALS.mass[index]
        com = [float(v) for v in inertial.find('origin').get('xyz').split()]
        assert tuple(com) == INERTIALS.com[index]
        inertia = inertial.find('inertia')
        assert tuple(float(inertia.get(k)) for k in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')
                     ) == INERTIALS.inertia[index]
    revolute = [j for j in root.findall('joint') if j.get('type') == 'revolute']
    for index, joint in enumerate(revolute):
        dynamics = joint.find('dynamics')
        assert float(dynamics.get('damping')) == INERTIALS.damping[index]
        assert float(dynamics.get('friction')) == INERTIALS.friction[index]


def test_the_default_inertials_are_the_configured_nominal_ones():
    assert arm_urdf(ARM) == arm_urdf(ARM, INERTIALS)
    renamed = ARM.replace(joint_names=('a', 'b', 'c', 'd', 'e'))
    root = ElementTree.fromstring(arm_urdf(renamed))
    assert root.find("link[@name='c_link']/inertial/mass").get('value') == repr(
        INERTIALS.mass[2])
