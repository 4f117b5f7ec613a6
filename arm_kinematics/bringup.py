"""
The bring-up: which nodes run, with which parameter files and remappings (no ROS import).

One description drives both ``ros2 launch arm_kinematics arm.launch.py`` (launch/arm.launch.py,
on a ROS install) and ``arm-kinematics up`` (the PyPI stack, which has no launch wheels), so
the two cannot drift. Parameter files are paths below the package's share directory.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Optional

from arm_kinematics.core.names import (
    ARM_CONFIG, CLOCK_TOPIC, FK_NODE, IK_NODE, MOCK_CONFIG, MOCK_HARDWARE_NODE, MOTION_NODE,
    SYSID_NODE)

PACKAGE = 'arm_kinematics'
# The nodes' modules: each executable runs <NODES_MODULE>.<executable>:main.
NODES_MODULE = PACKAGE + '.nodes'


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of the bring-up: ``executable`` of this package run as ``name``."""

    executable: str
    name: str
    # Parameter files after the arm's, package-relative (share/arm_kinematics/...).
    parameter_files: tuple[str, ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    # Started only when the mock arm stands in for the hardware (use_mock).
    mock_only: bool = False


# Every node of the package, the one list: setup.py's console scripts, the launch file,
# arm-kinematics up and the tests derive from it. A new node: its module in nodes/, a line here.
NODES = (
    NodeSpec(MOCK_HARDWARE_NODE, MOCK_HARDWARE_NODE, (MOCK_CONFIG,), mock_only=True),
    NodeSpec(FK_NODE, FK_NODE),
    NodeSpec(IK_NODE, IK_NODE),
    NodeSpec(SYSID_NODE, SYSID_NODE),
    NodeSpec(MOTION_NODE, MOTION_NODE),
)

# Launch arguments (and arm-kinematics up options), with their defaults and meaning.
ARGUMENTS = {
    'use_sim_time': ('false', f'nodes follow {CLOCK_TOPIC} (the mock publishes it when true)'),
    'namespace': ('', 'push every node into this namespace'),
    'use_mock': ('true', 'start mock_hardware, the simulated arm (false: a real arm)'),
    'arm_config': ('', f'the arm parameter file (empty: the packaged {ARM_CONFIG})'),
}


# The nodes' console scripts enter here: stop signals handled before the node's module loads.
ENTRY_MODULE = PACKAGE + '.ros.stopping'


def console_scripts() -> list[str]:
    """Return setup.py's console scripts of the nodes: ``<executable> = <entry>:<executable>``."""
    return [f'{spec.executable} = {ENTRY_MODULE}:{spec.executable}' for spec in NODES]


def nodes(use_mock: bool = True) -> list[NodeSpec]:
    """Return the nodes to start, in order (the mock first, so the arm exists)."""
    return [spec for spec in NODES if use_mock or not spec.mock_only]


def parameter_files(spec: NodeSpec, share: pathlib.Path,
                    arm_config: Optional[str] = None) -> list[str]:
    """Return a node's parameter files: the arm's (``arm_config`` or packaged), then its own."""
    return [arm_config or str(share / ARM_CONFIG), *(str(share / f) for f in spec.parameter_files)]


def ros_arguments(spec: NodeSpec, share: pathlib.Path, use_sim_time: bool = False,
                  namespace: str = '', arm_config: Optional[str] = None) -> list[str]:
    """Return the ``--ros-args`` that start ``spec`` as the launch file starts it."""
    args = ['-r', f'__node:={spec.name}']
    if namespace:
        args += ['-r', f'__ns:={_absolute(namespace)}']
    for source, target in spec.remappings:
        args += ['-r', f'{source}:={target}']
    for path in parameter_files(spec, share, arm_config):
        args += ['--params-file', path]
    args += ['-p', f'use_sim_time:={str(use_sim_time).lower()}']
    return args


def _absolute(namespace: str) -> str:
    return namespace if namespace.startswith('/') else '/' + namespace


def as_bool(text: str | bool) -> bool:
    """Read a launch-style boolean ('true'/'false', any case; bools pass through)."""
    if isinstance(text, bool):
        return text
    value = str(text).strip().lower()
    if value not in ('true', 'false', '1', '0'):
        raise ValueError(f'expected true or false, got {text!r}')
    return value in ('true', '1')
