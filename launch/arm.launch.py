"""
The arm's bring-up on a ROS 2 install: ``ros2 launch arm_kinematics arm.launch.py``.

Arguments: use_sim_time, namespace, use_mock, arm_config (``ros2 launch ... --show-args``).
The nodes, their parameter files and remappings come from arm_kinematics.bringup, the same
description ``arm-kinematics up`` starts on the PyPI stack.
"""

import pathlib

from ament_index_python.packages import get_package_share_directory
from arm_kinematics import bringup
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    share = pathlib.Path(get_package_share_directory(bringup.PACKAGE))
    value = {name: LaunchConfiguration(name).perform(context) for name in bringup.ARGUMENTS}
    use_sim_time = bringup.as_bool(value['use_sim_time'])
    return [
        Node(package=bringup.PACKAGE, executable=spec.executable, name=spec.name,
             namespace=value['namespace'],
             parameters=[*bringup.parameter_files(spec, share, value['arm_config'] or None),
                         {'use_sim_time': use_sim_time}],
             remappings=list(spec.remappings), output='screen')
        for spec in bringup.nodes(bringup.as_bool(value['use_mock']))]


def generate_launch_description():
    """Declare the arguments, then start the bring-up's nodes."""
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, (default, text) in bringup.ARGUMENTS.items()]
    return LaunchDescription([*arguments, OpaqueFunction(function=_nodes)])
