"""package.xml declares every runtime import of the package, by its rosdep key."""

import ast
import pathlib
import sys
import xml.etree.ElementTree as ElementTree

REPO = pathlib.Path(__file__).resolve().parents[1]
SOURCES = [*(REPO / 'arm_kinematics').rglob('*.py'), *(REPO / 'launch').glob('*.py')]
# Import name -> rosdep key. ROS packages are their own keys.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'scipy': 'python3-scipy',
    'pinocchio': 'pinocchio',          # ros-jazzy-pinocchio
    'rosbags': 'python3-rosbags-pip',  # a pip key only
    'cvxpy': 'python3-cvxpy-pip',      # a pip key only
}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'diagnostic_msgs',
                'geometry_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs', 'trajectory_msgs',
                'rosgraph_msgs', 'action_msgs', 'visualization_msgs', 'ament_index_python',
                'arm_kinematics_interfaces', 'launch', 'launch_ros'}
# Imports with no rosdep key at all; the README says how a ROS install gets them (pip).
NO_KEY = {'viser', 'yourdfpy', 'ruckig', 'toppra'}


def third_party_imports() -> dict:
    """{top-level module: first file importing it}, outside the standard library."""
    found: dict = {}
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module
                     and node.level == 0 else [])
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != 'arm_kinematics':
                    found.setdefault(top, path.relative_to(REPO))
    return found


def declared() -> set:
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    return {e.text.strip() for tag in ('depend', 'exec_depend') for e in root.iter(tag)}


def test_every_runtime_import_has_its_rosdep_key_in_package_xml():
    keys = declared()
    missing = []
    for module, where in sorted(third_party_imports().items()):
        if module in NO_KEY:
            continue
        key = module if module in ROS_PACKAGES else ROSDEP_KEYS.get(module)
        assert key is not None, (f'{where} imports {module}: add its rosdep key to '
                                 'test_dependencies.ROSDEP_KEYS and package.xml')
        if key not in keys:
            missing.append(f'{key} (imported as {module} in {where})')
    assert not missing, 'package.xml lacks <exec_depend> for: ' + ', '.join(missing)


def test_the_scan_sees_the_package_imports():
    found = third_party_imports()
    assert {'rclpy', 'numpy', 'rosbags', 'yaml'} <= set(found)
