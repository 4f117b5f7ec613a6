"""
URDF of the configured arm, for RViz and robot_state_publisher (plain Python, no ROS).

Each joint's origin is the translation that precedes its rotation in the chain
``Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4)``, its axis
the rotation's axis; the fixed frame ``tool0`` sits on the tool point. Lengths in metres.

Every moving link carries its ``<inertial>`` (mass [kg], origin = centre of mass in the link
frame [m], inertia about it [kg m^2]) and every joint its ``<dynamics damping friction>``
(viscous [N m s/rad], Coulomb [N m]), from
:class:`~arm_kinematics.core.inertials.ArmInertials`. base_link has none (KDL and
robot_state_publisher warn about a root link with an inertia). URDF has no element for the
rotor's armature: a comment on each joint states it (add it to ``model.armature`` when loading
the URDF into Pinocchio).

Every body with a collision capsule
(:func:`~arm_kinematics.core.collision_geometry.arm_capsules`) carries it as ``<collision>``
elements: a ``<cylinder>`` along the segment and a ``<sphere>`` on each end (urdfdom, which
Pinocchio reads URDF with, and yourdfpy both refuse ``<capsule>``).
"""

from __future__ import annotations

import math
from typing import Optional
from xml.sax.saxutils import quoteattr

from arm_kinematics.core.collision_geometry import (
    arm_capsules, Capsule, CollisionConfig, nominal_collision)
from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.inertials import ArmInertials, link_name, nominal_inertials
from arm_kinematics.core.names import BASE_FRAME, TOOL_FRAME

# Radius of the drawn links [m]; visual only.
LINK_RADIUS = 0.012


def joint_origins(arm: ArmConfig) -> list[tuple[tuple[float, float, float], tuple[int, int, int]]]:
    """(origin xyz [m], axis) of each joint in ``arm.joint_names`` order."""
    return [
        ((0.0, 0.0, arm.l0), (0, 0, 1)),
        ((0.0, 0.0, 0.0), (0, 1, 0)),
        ((arm.l1, 0.0, 0.0), (0, 1, 0)),
        ((arm.l2, arm.d1, 0.0), (0, 1, 0)),
        ((arm.l3, arm.d1, arm.d2), (1, 0, 0)),
    ]


def arm_urdf(arm: ArmConfig, inertials: Optional[ArmInertials] = None,
             robot_name: str = 'arm_kinematics',
             collision: Optional[CollisionConfig] = None) -> str:
    """
    URDF text of the arm: base_link, one revolute joint per configured joint, tool0.

    ``inertials``: an :class:`~arm_kinematics.core.inertials.ArmInertials` for this arm's
    joints; None takes the nominal ones of the packaged ``config/arm.yaml``, given this arm's
    joint names. ``collision``: the capsules' radii; None takes the packaged ones.
    """
    if inertials is None:
        inertials = nominal_inertials().replace(joint_names=arm.joint_names)
    capsules = {c.name: c for c in arm_capsules(arm, collision or nominal_collision())}
    origins = joint_origins(arm)
    lines = ['<?xml version="1.0"?>', f'<robot name={quoteattr(robot_name)}>',
             _link(BASE_FRAME, (0.0, 0.0, arm.l0), collision=capsules.get(BASE_FRAME))]
    parent = BASE_FRAME
    for index, name in enumerate(arm.joint_names):
        xyz, axis = origins[index]
        child = link_name(name)
        # Draw each link towards the next joint's origin (the tool point for the last one).
        reach = origins[index + 1][0] if index + 1 < len(origins) else (0.0, 0.0, 0.0)
        lines += [
            f'  <joint name={quoteattr(name)} type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_vector(xyz)}" rpy="0 0 0"/>',
            f'    <axis xyz="{_vector(axis)}"/>',
            f'    <limit lower="{arm.lower[index]!r}" upper="{arm.upper[index]!r}" '
            f'effort="{arm.effort[index]!r}" velocity="{arm.velocity[index]!r}"/>',
            f'    <dynamics damping="{inertials.damping[index]!r}" '
            f'friction="{inertials.friction[index]!r}"/>',
            f'    <!-- armature (rotor inertia through the gearbox, no URDF element): '
            f'{inertials.armature[index]!r} kg m^2 -->',
            '  </joint>',
            _link(child, reach, _inertial(inertials, index), capsules.get(child)),
        ]
        parent = child
    lines += [
        f'  <joint name="{TOOL_FRAME}_joint" type="fixed">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{TOOL_FRAME}"/>',
        '    <origin xyz="0 0 0" rpy="0 0 0"/>',
        '  </joint>',
        f'  <link name="{TOOL_FRAME}"/>',
        '</robot>',
        '',
    ]
    return '\n'.join(lines)


def _inertial(inertials: ArmInertials, index: int) -> list[str]:
    """Return the ``<inertial>`` element of link ``index``: mass, COM, inertia about the COM."""
    ixx, ixy, ixz, iyy, iyz, izz = inertials.inertia[index]
    return [
        '    <inertial>',
        f'      <origin xyz="{_vector(inertials.com[index])}" rpy="0 0 0"/>',
        f'      <mass value="{inertials.mass[index]!r}"/>',
        f'      <inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" '
        f'iyz="{iyz!r}" izz="{izz!r}"/>',
        '    </inertial>',
    ]


def _link(name: str, towards: tuple[float, float, float],
          inertial: Optional[list[str]] = None, collision: Optional[Capsule] = None) -> str:
    """Describe a link drawn as a box from its origin to ``towards`` [m] (none if zero)."""
    body = list(inertial or [])
    if any(towards):
        size = tuple(max(abs(v), 2 * LINK_RADIUS) for v in towards)
        middle = tuple(0.5 * v for v in towards)
        body += [
            '    <visual>',
            f'      <origin xyz="{_vector(middle)}" rpy="0 0 0"/>',
            f'      <geometry><box size="{_vector(size)}"/></geometry>',
            '    </visual>',
        ]
    if collision is not None:
        body += _collision(collision)
    if not body:
        return f'  <link name="{name}"/>'
    return '\n'.join([f'  <link name="{name}">', *body, '  </link>'])


def _collision(capsule: Capsule) -> list[str]:
    """Return ``<collision>`` elements of a capsule: a cylinder between two spheres."""
    radius = repr(capsule.radius)
    elements = []
    if capsule.length > 0.0:
        # The cylinder's axis is its frame's z: Rz(yaw) Ry(pitch) turns z onto the segment.
        dx, dy, dz = (b - a for a, b in zip(capsule.start, capsule.end))
        pitch, yaw = math.atan2(math.hypot(dx, dy), dz), math.atan2(dy, dx)
        middle = tuple(0.5 * (a + b) for a, b in zip(capsule.start, capsule.end))
        elements += [
            '    <collision>',
            f'      <origin xyz="{_vector(middle)}" rpy="0.0 {pitch!r} {yaw!r}"/>',
            f'      <geometry><cylinder radius="{radius}" length="{capsule.length!r}"/>'
            '</geometry>',
            '    </collision>',
        ]
    for end in (capsule.start, capsule.end)[:2 if capsule.length > 0.0 else 1]:
        elements += [
            '    <collision>',
            f'      <origin xyz="{_vector(end)}" rpy="0 0 0"/>',
            f'      <geometry><sphere radius="{radius}"/></geometry>',
            '    </collision>',
        ]
    return elements


def _vector(values: tuple[float, ...]) -> str:
    return ' '.join(repr(float(v)) if isinstance(v, float) else str(v) for v in values)


def replace_inertials(urdf: str, links: dict, joints: dict) -> str:
    """
    Return URDF text with identified ``<inertial>`` and ``<dynamics>`` in place of the old.

    ``links`` {link: (mass [kg], COM (3,) [m], (ixx, ixy, ixz, iyy, iyz, izz) about the COM
    [kg m^2])}, in the link frame (for a moving joint's child link, the joint's frame);
    ``joints`` {joint: (damping [N m s/rad], friction [N m], armature [kg m^2])}. Links hung
    on a listed link by fixed joints lose their ``<inertial>``: the identified body holds them
    (Pinocchio merges them into it). Armature has no URDF element: a comment in the joint
    states it. ValueError naming a link or joint the URDF does not have.
    """
    import xml.etree.ElementTree as ElementTree

    root = ElementTree.fromstring(urdf)
    by_name = {e.get('name'): e for e in root.findall('link')}
    joint_elements = {e.get('name'): e for e in root.findall('joint')}
    for name in links:
        if name not in by_name:
            raise ValueError(f'the URDF has no link {name!r}')
    for name in joints:
        if name not in joint_elements:
            raise ValueError(f'the URDF has no joint {name!r}')
    children: dict = {}
    for joint in joint_elements.values():
        if joint.get('type') == 'fixed':
            children.setdefault(joint.find('parent').get('link'), []).append(
                joint.find('child').get('link'))
    merged = set()
    stack = [c for name in links for c in children.get(name, [])]
    while stack:
        name = stack.pop()
        if name not in merged and name not in links:
            merged.add(name)
            stack += children.get(name, [])
    for name in merged:
        for old in by_name[name].findall('inertial'):
            by_name[name].remove(old)
    for name, (mass, com, inertia) in links.items():
        link = by_name[name]
        for old in link.findall('inertial'):
            link.remove(old)
        inertial = ElementTree.Element('inertial')
        ElementTree.SubElement(inertial, 'origin', xyz=_vector(tuple(float(v) for v in com)),
                               rpy='0 0 0')
        ElementTree.SubElement(inertial, 'mass', value=repr(float(mass)))
        ElementTree.SubElement(inertial, 'inertia', **{
            key: repr(float(v)) for key, v in zip(('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'),
                                                  inertia)})
        link.insert(0, inertial)
    for name, (damping, friction, armature) in joints.items():
        joint = joint_elements[name]
        for old in joint.findall('dynamics'):
            joint.remove(old)
        joint.append(ElementTree.Element('dynamics', damping=repr(float(damping)),
                                         friction=repr(float(friction))))
        joint.append(ElementTree.Comment(f' armature (rotor inertia): {float(armature)!r} '
                                         'kg m^2 '))
    ElementTree.indent(root, space='  ')
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(root, encoding='unicode') + '\n'
