"""
The collision model's ROS parameters: ``collision.*`` and ``environment.*``, read-only.

The same keys as ``config/arm.yaml`` (:class:`~arm_kinematics.core.collision_geometry.
CollisionConfig`); boxes are declared by name in ``environment.boxes``, each with
``environment.<name>.center`` and ``.size`` [m] and an optional ``.yaw`` [rad], usually from a
parameter file of their own read after the arm's.
"""

from __future__ import annotations

from arm_kinematics.core.collision_geometry import CollisionConfig, nominal_collision
from arm_kinematics.core.config import ArmConfig
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

_DESCRIPTIONS = {
    'collision.base_radius': "radius of base_link's column, base plate to shoulder axis [m]",
    'collision.link_radius': 'capsule radius per moving link, joint order; 0: no shape [m]',
    'collision.disabled_pairs': "'body body' pairs never checked (an SRDF's disable_collisions)",
    'environment.ground_z': 'the ground: the half space below this height in base_link [m]',
    'environment.boxes': 'names of obstacle boxes, each with environment.<name>.center, .size '
                         '[m] and .yaw [rad]',
}


def declare_collision_parameters(node: Node, arm: ArmConfig) -> CollisionConfig:
    """
    Declare the collision and environment parameters (read-only) and return their config.

    Defaults: the packaged config/arm.yaml's. Raises ConfigError naming a bad value.
    """
    nominal = nominal_collision()
    defaults = {
        'collision.base_radius': nominal.base_radius,
        'collision.link_radius': list(nominal.link_radius),
        'collision.disabled_pairs': [' '.join(pair) for pair in nominal.disabled_pairs],
        'environment.ground_z': nominal.ground_z,
        # By type: an empty list default would make a byte array.
        'environment.boxes': Parameter.Type.STRING_ARRAY,
    }
    values = {name: _declare(node, name, default, _DESCRIPTIONS[name])
              for name, default in defaults.items()}
    for box in values['environment.boxes'] or ():
        prefix = f'environment.{box}.'
        for key, default, text in (
                ('center', Parameter.Type.DOUBLE_ARRAY, f'centre of box {box} in base_link [m]'),
                ('size', Parameter.Type.DOUBLE_ARRAY, f'full size of box {box} along x, y, z [m]'),
                ('yaw', 0.0, f'yaw of box {box} about z [rad]')):
            values[prefix + key] = _declare(node, prefix + key, default, text)
    config = CollisionConfig.from_parameters(values)
    config.check_names(arm)
    return config


def _declare(node: Node, name: str, default, description: str):
    descriptor = ParameterDescriptor(description=description, read_only=True)
    return node.declare_parameter(name, default, descriptor).value
