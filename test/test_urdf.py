"""The generated URDF, walked joint by joint, gives the same FK as the core."""

import xml.etree.ElementTree as ElementTree

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_base_to_tool
from arm_kinematics.core.names import BASE_FRAME, TOOL_FRAME
from arm_kinematics.core.urdf import arm_urdf
import numpy as np

ARM = default_config()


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
