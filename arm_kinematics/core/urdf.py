"""
URDF of the configured arm, for RViz and robot_state_publisher (plain Python, no ROS).

Each joint's origin is the translation that precedes its rotation in the chain
``Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4)``, its axis
the rotation's axis; the fixed frame ``tool0`` sits on the tool point. Lengths in metres.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from arm_kinematics.core.config import ArmConfig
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


def link_name(joint: str) -> str:
    """Name of the link a joint moves."""
    return f'{joint}_link'


def arm_urdf(arm: ArmConfig, robot_name: str = 'arm_kinematics') -> str:
    """URDF text of the arm: base_link, one revolute joint per configured joint, tool0."""
    origins = joint_origins(arm)
    lines = ['<?xml version="1.0"?>', f'<robot name={quoteattr(robot_name)}>',
             _link(BASE_FRAME, (0.0, 0.0, arm.l0))]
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
            '  </joint>',
            _link(child, reach),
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


def _link(name: str, towards: tuple[float, float, float]) -> str:
    """Describe a link drawn as a box from its origin to ``towards`` [m] (none if zero)."""
    size = tuple(max(abs(v), 2 * LINK_RADIUS) for v in towards)
    if not any(towards):
        return f'  <link name="{name}"/>'
    middle = tuple(0.5 * v for v in towards)
    return '\n'.join((
        f'  <link name="{name}">',
        '    <visual>',
        f'      <origin xyz="{_vector(middle)}" rpy="0 0 0"/>',
        f'      <geometry><box size="{_vector(size)}"/></geometry>',
        '    </visual>',
        '  </link>',
    ))


def _vector(values: tuple[float, ...]) -> str:
    return ' '.join(repr(float(v)) if isinstance(v, float) else str(v) for v in values)
