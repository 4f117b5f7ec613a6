"""The architecture, checked: the pure core never imports ROS, and no node imports another."""

import ast
import pathlib
import subprocess
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'arm_kinematics'
# Subpackages of plain Python and numpy: no rclpy, no ROS message package.
PURE = ('core', 'dynamics', 'identification', 'logs')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'ament_index_python')


def is_ros(module: str) -> bool:
    top = module.split('.')[0]
    return top in ROS_MODULES or top.endswith(ROS_SUFFIXES)


def imported_modules(path: pathlib.Path) -> set:
    """Every module a file imports, at any depth of the code (function-level imports too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return found


def pure_files():
    return sorted(p for sub in PURE for p in (PACKAGE / sub).rglob('*.py'))


@pytest.mark.parametrize('path', pure_files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_pure_module_imports_no_ros(path):
    ros = sorted(m for m in imported_modules(path) if is_ros(m))
    assert not ros, f'{path.relative_to(PACKAGE)} imports {ros}'


def test_importing_the_whole_pure_core_loads_no_ros():
    modules = ['arm_kinematics.' + '.'.join(p.relative_to(PACKAGE).with_suffix('').parts)
               for p in pure_files() if p.name != '__init__.py']
    script = ('import importlib, sys\n'
              f'for m in {modules!r}: importlib.import_module(m)\n'
              'print("\\n".join(sorted(sys.modules)))')
    loaded = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            check=True).stdout.split()
    assert not [m for m in loaded if is_ros(m)]


def test_no_node_module_imports_another():
    nodes = {p.stem for p in (PACKAGE / 'nodes').glob('*.py') if p.name != '__init__.py'}
    assert nodes >= {'fk_node', 'ik_node', 'mock_hardware', 'sysid_node'}
    for path in PACKAGE.rglob('*.py'):
        others = {m for m in imported_modules(path) if m.startswith('arm_kinematics.nodes.')
                  and m.split('.')[2] != path.stem}
        assert not others, f'{path.relative_to(PACKAGE)} imports node module(s) {others}'


def test_the_check_itself_sees_ros_imports(tmp_path):
    probe = tmp_path / 'probe.py'
    probe.write_text('def f():\n    from sensor_msgs.msg import JointState\nimport rclpy.node\n')
    assert {m for m in imported_modules(probe) if is_ros(m)} == {'sensor_msgs.msg', 'rclpy.node'}
