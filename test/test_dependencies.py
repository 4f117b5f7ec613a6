"""
package.xml declares every import of the package and of its tests, by its rosdep key.

The package's imports (arm_kinematics/, launch/) must be ``<exec_depend>`` (or ``<depend>``);
the tests' imports (test/) must be declared too, as ``<test_depend>`` when the package itself
does not need them; and every ``<test_depend>`` must be imported by a test, so none goes stale.
The keys are rosdistro's (rosdep/python.yaml, rosdep/base.yaml); ROS packages are their own.
"""

import ast
import pathlib
import sys
import xml.etree.ElementTree as ElementTree

REPO = pathlib.Path(__file__).resolve().parents[1]
SOURCES = [*(REPO / 'arm_kinematics').rglob('*.py'), *(REPO / 'launch').glob('*.py')]
TEST_SOURCES = sorted((REPO / 'test').rglob('*.py'))
# The tests' own helper modules (ros_harness, soak_load, ...), imported by name from test/.
TEST_MODULES = {path.stem for path in TEST_SOURCES}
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
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
    'PIL': 'python3-pil',              # Pillow
    'websockets': 'python3-websockets',
    'yourdfpy': 'python3-yourdfpy-pip',  # a pip key only (ros/rosdistro#41102)
}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'diagnostic_msgs',
                'geometry_msgs', 'sensor_msgs', 'std_msgs', 'std_srvs', 'trajectory_msgs',
                'rosgraph_msgs', 'action_msgs', 'visualization_msgs', 'ament_index_python',
                'arm_kinematics_interfaces', 'launch', 'launch_ros', 'ament_flake8',
                'ament_pep257'}
# Imports with no rosdep key at all; the README says how a ROS install gets them (pip).
NO_KEY = {'viser', 'ruckig', 'toppra'}
RUNTIME_TAGS = ('depend', 'exec_depend')
TEST_TAGS = ('depend', 'exec_depend', 'test_depend')


def third_party_imports(sources=SOURCES, local=frozenset()) -> dict:
    """{top-level module: first file importing it}, outside the standard library and ``local``."""
    found: dict = {}
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module] if isinstance(node, ast.ImportFrom) and node.module
                     and node.level == 0 else [])
            for name in names:
                top = name.split('.')[0]
                if (top not in sys.stdlib_module_names and top != 'arm_kinematics'
                        and top not in local):
                    found.setdefault(top, path.relative_to(REPO))
    return found


def imports_of_tests() -> dict:
    """Return the tests' third-party imports, as :func:`third_party_imports`."""
    return third_party_imports(TEST_SOURCES, TEST_MODULES)


def declared(tags=RUNTIME_TAGS) -> set:
    root = ElementTree.parse(REPO / 'package.xml').getroot()
    return {e.text.strip() for tag in tags for e in root.iter(tag)}


def missing_keys(imports: dict, keys: set) -> list[str]:
    """Return 'key (imported as module in file)' for each import whose key is not in ``keys``."""
    missing = []
    for module, where in sorted(imports.items()):
        if module in NO_KEY:
            continue
        key = module if module in ROS_PACKAGES else ROSDEP_KEYS.get(module)
        assert key is not None, (f'{where} imports {module}: add its rosdep key to '
                                 'test_dependencies.ROSDEP_KEYS and package.xml')
        if key not in keys:
            missing.append(f'{key} (imported as {module} in {where})')
    return missing


def test_every_runtime_import_has_its_rosdep_key_in_package_xml():
    missing = missing_keys(third_party_imports(), declared())
    assert not missing, 'package.xml lacks <exec_depend> for: ' + ', '.join(missing)


def test_every_test_import_has_its_rosdep_key_in_package_xml():
    missing = missing_keys(imports_of_tests(), declared(TEST_TAGS))
    assert not missing, 'package.xml lacks <test_depend> for: ' + ', '.join(missing)


def test_every_test_depend_is_imported_by_a_test():
    keys = {module if module in ROS_PACKAGES else ROSDEP_KEYS.get(module)
            for module in imports_of_tests()}
    stale = declared(('test_depend',)) - keys
    assert not stale, f'<test_depend> that no test imports: {sorted(stale)}'


def test_the_scan_sees_the_imports_of_the_package_and_its_tests():
    assert {'rclpy', 'numpy', 'rosbags', 'yaml'} <= set(third_party_imports())
    assert {'pytest', 'hypothesis', 'PIL', 'websockets', 'std_srvs', 'yourdfpy'} <= set(
        imports_of_tests())
    assert not TEST_MODULES & set(imports_of_tests())
