"""
The architecture, checked: imports run down the layers only.

The pure modules never import ROS, no node imports another, and fk_node and ik_node load
nothing of identification or logs.
"""

import ast
import pathlib
import subprocess
import sys
from typing import Optional

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'arm_kinematics'
# Plain Python and numpy (viser for view/app.py): no rclpy, no ROS message package. Entries are
# subpackages (every module in them) or single modules, relative to the package.
PURE = ('core', 'dynamics', 'identification', 'logs', 'motion', 'view/scene.py',
        'view/state.py', 'view/app.py', 'bringup.py', 'cli/errors.py')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')
ROS_MODULES = ('rclpy', 'rosidl_runtime_py', 'ament_index_python')
# The layers, bottom first: a module imports from its own part (its subpackage or module) and
# from lower layers only, never from a higher one nor from another part of its own layer.
# Module-level and function-level imports count alike (a deferred import still runs the other
# way at run time), and so do TYPE_CHECKING imports (they say which way the dependency goes).
LAYERS = (
    ('core',),
    ('dynamics', 'logs'),
    ('identification', 'motion'),
    ('ros',),
    ('nodes', 'view', 'bringup'),
    ('cli',),
    ('demo',),
)
# fk_node and ik_node answer in real time: none of these may load with them.
NOT_IN_FK_IK = ('arm_kinematics.identification', 'arm_kinematics.logs', 'rosbags')
# And what each may not load beyond that. ik_node refuses colliding IK solutions (issue 19)
# with motion.collision's model, which is Pinocchio's geometry model with coal: it loads
# pinocchio and coal (their checks take microseconds a branch, and the model is built once at
# start-up). fk_node needs neither and still loads neither.
NOT_IN_NODE = {'fk_node': NOT_IN_FK_IK + ('pinocchio', 'coal'), 'ik_node': NOT_IN_FK_IK}


def is_ros(module: str) -> bool:
    top = module.split('.')[0]
    return top in ROS_MODULES or top.endswith(ROS_SUFFIXES)


def module_name(path: pathlib.Path, root: pathlib.Path = PACKAGE.parent) -> str:
    """Return the dotted name of a module file below ``root`` (``__init__``: the package)."""
    parts = path.relative_to(root).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def is_package_module(name: str) -> bool:
    """Return True if ``name`` is a module or subpackage of arm_kinematics."""
    below = PACKAGE.parent.joinpath(*name.split('.'))
    return name.split('.')[0] == PACKAGE.name and (
        below.with_suffix('.py').is_file() or (below / '__init__.py').is_file())


def imported_modules(path: pathlib.Path, package: Optional[str] = None) -> set:
    """
    Every module a file imports, at any depth of the code (function-level imports too).

    Relative imports are resolved against ``package``, the file's own package (found from its
    place below the repository when not given). ``from pkg import name`` counts ``pkg.name``
    too when that is one of arm_kinematics' modules.
    """
    if package is None:
        name = module_name(path)
        package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module
            else:
                parts = package.split('.')
                if node.level - 1 >= len(parts):
                    raise ValueError(f'{path}: relative import beyond the top-level package')
                base = '.'.join(parts[:len(parts) - (node.level - 1)]
                                + ([node.module] if node.module else []))
            found.add(base)
            found |= {f'{base}.{alias.name}' for alias in node.names
                      if is_package_module(f'{base}.{alias.name}')}
    return found


def part_of(module: str) -> Optional[str]:
    """Return the part (first name below arm_kinematics) of a package module; None: the root."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else None


LAYER_OF = {part: index for index, parts in enumerate(LAYERS) for part in parts}


def upward_imports(path: pathlib.Path, package: Optional[str] = None,
                   module: Optional[str] = None) -> list:
    """Return the package modules ``path`` imports that are not below it (its own part aside)."""
    own = part_of(module or module_name(path))
    if own is None:
        return []
    wrong = set()
    for imported in imported_modules(path, package):
        if imported.split('.')[0] != PACKAGE.name:
            continue
        other = part_of(imported)
        if other is None or other == own:
            continue
        if LAYER_OF[other] >= LAYER_OF[own]:
            wrong.add(imported)
    return sorted(wrong)


def pure_files():
    files = set()
    for entry in PURE:
        path = PACKAGE / entry
        assert path.exists(), f'PURE names {entry}, which is not there'
        files |= set(path.rglob('*.py')) if path.is_dir() else {path}
    # Importing a module runs its packages' __init__ first: those must be pure as well.
    for path in list(files):
        for parent in path.relative_to(PACKAGE).parents:
            files.add(PACKAGE / parent / '__init__.py')
    return sorted(files)


PURE_MODULES = {module_name(p) for p in pure_files()}


def impure_package_imports(path: pathlib.Path, package: Optional[str] = None) -> list:
    """Return the package's modules, not pure, that ``path`` imports (their ROS comes along)."""
    return sorted(m for m in imported_modules(path, package)
                  if m.split('.')[0] == PACKAGE.name and m not in PURE_MODULES)


@pytest.mark.parametrize('path', pure_files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_pure_module_imports_no_ros(path):
    ros = sorted(m for m in imported_modules(path) if is_ros(m))
    assert not ros, f'{path.relative_to(PACKAGE)} imports {ros}'
    # Nor does it import a module of the package that may: its ROS would come along.
    impure = impure_package_imports(path)
    assert not impure, f'{path.relative_to(PACKAGE)} imports {impure}, not a pure module'


def test_every_part_of_the_package_has_a_layer():
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == '.py' and p.name != '__init__.py')
             or (p.is_dir() and (p / '__init__.py').is_file())}
    assert parts == set(LAYER_OF), f'LAYERS lacks {parts - set(LAYER_OF)} or names gone ones'


@pytest.mark.parametrize('path', sorted(PACKAGE.rglob('*.py')),
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_layers(path):
    wrong = upward_imports(path)
    assert not wrong, (f'{path.relative_to(PACKAGE)} (layer {part_of(module_name(path))}) '
                       f'imports {wrong}, of its own layer or above: {LAYERS}')


def test_the_layer_check_catches_an_upward_import(tmp_path):
    probe = tmp_path / 'probe.py'
    # core importing dynamics, at function level and relatively: caught.
    probe.write_text('import math\ndef f():\n    from ..dynamics import simulation\n')
    assert upward_imports(probe, 'arm_kinematics.core', 'arm_kinematics.core.probe') == [
        'arm_kinematics.dynamics', 'arm_kinematics.dynamics.simulation']
    # A sibling of the same layer (dynamics -> logs) is refused too.
    probe.write_text('from arm_kinematics.logs.joint_log import JointLog\n')
    assert upward_imports(probe, 'arm_kinematics.dynamics', 'arm_kinematics.dynamics.probe') == [
        'arm_kinematics.logs.joint_log']
    # ros importing identification under TYPE_CHECKING: downwards, allowed.
    probe.write_text('from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
                     '    from arm_kinematics.identification.experiments import TrajectoryPlan\n')
    assert upward_imports(probe, 'arm_kinematics.ros', 'arm_kinematics.ros.probe') == []
    # ... and the same import in core is upwards.
    assert upward_imports(probe, 'arm_kinematics.core', 'arm_kinematics.core.probe') == [
        'arm_kinematics.identification.experiments']


@pytest.mark.parametrize('node', ['fk_node', 'ik_node'])
def test_fk_and_ik_node_load_nothing_of_identification_or_logs(node):
    script = (f'import sys\nimport arm_kinematics.nodes.{node}\n'
              'print("\\n".join(sorted(sys.modules)))')
    loaded = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            check=True).stdout.split()
    assert f'arm_kinematics.nodes.{node}' in loaded
    assert not [m for m in loaded if m.startswith(NOT_IN_NODE[node])]


def test_setup_py_needs_no_third_party_import():
    # setup.py imports the bring-up's list of nodes at build time, before any dependency:
    # without site-packages (-S) nor PYTHONPATH (-E), from the source tree.
    script = ('import sys\nimport arm_kinematics.bringup\n'
              'print("\\n".join(sorted(sys.modules)))')
    loaded = subprocess.run([sys.executable, '-E', '-S', '-c', script], capture_output=True,
                            text=True, check=True, cwd=PACKAGE.parent).stdout.split()
    third_party = [m for m in loaded if m.split('.')[0] not in sys.stdlib_module_names
                   and m.split('.')[0] not in (PACKAGE.name, '__main__')]
    assert not third_party


def test_importing_the_whole_pure_core_loads_no_ros():
    modules = sorted(PURE_MODULES)
    script = ('import importlib, sys\n'
              f'for m in {modules!r}: importlib.import_module(m)\n'
              'print("\\n".join(sorted(sys.modules)))')
    loaded = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            check=True).stdout.split()
    assert not [m for m in loaded if is_ros(m)]


def test_no_node_module_imports_another():
    from arm_kinematics.bringup import NODES

    nodes = {p.stem for p in (PACKAGE / 'nodes').glob('*.py') if p.name != '__init__.py'}
    assert nodes == {spec.executable for spec in NODES}, 'bringup.NODES lists every node module'
    for path in PACKAGE.rglob('*.py'):
        others = {m for m in imported_modules(path) if m.startswith('arm_kinematics.nodes.')
                  and m.split('.')[2] != path.stem}
        assert not others, f'{path.relative_to(PACKAGE)} imports node module(s) {others}'


def test_the_check_itself_sees_ros_imports(tmp_path):
    probe = tmp_path / 'probe.py'
    probe.write_text('def f():\n    from sensor_msgs.msg import JointState\nimport rclpy.node\n')
    assert {m for m in imported_modules(probe, 'x') if is_ros(m)} == {
        'sensor_msgs.msg', 'rclpy.node'}


def test_the_check_itself_resolves_relative_imports(tmp_path):
    probe = tmp_path / 'probe.py'
    probe.write_text('from . import state\nfrom .scene import ArmScene\n'
                     'def f():\n    from ..ros import session\n    from .. import nodes\n')
    assert imported_modules(probe, 'arm_kinematics.view') == {
        'arm_kinematics.view', 'arm_kinematics.view.state', 'arm_kinematics.view.scene',
        'arm_kinematics', 'arm_kinematics.ros', 'arm_kinematics.ros.session',
        'arm_kinematics.nodes'}
    probe.write_text('from .fk_node import FKNode\n')
    assert imported_modules(probe, 'arm_kinematics.nodes') == {'arm_kinematics.nodes.fk_node'}
    # A pure module importing the ROS side, relatively, is caught as an impure import.
    probe.write_text('from ..ros import session\n')
    assert impure_package_imports(probe, 'arm_kinematics.view') == [
        'arm_kinematics.ros', 'arm_kinematics.ros.session']
