"""The colcon install layout that the ament index and `ros2 run` rely on (after make setup)."""

import filecmp
import importlib
import os
from pathlib import Path
import re
import sys

from ament_index_python.packages import get_package_prefix
from ament_index_python.packages import get_package_share_directory
from arm_kinematics.bringup import NODES
import pytest

PACKAGE = 'arm_kinematics'
REPO = Path(__file__).resolve().parents[1]
# Console scripts under <prefix>/lib/arm_kinematics/, where `ros2 run arm_kinematics <exe>`
# looks: the CLI and every node of the bring-up (setup.py installs the same list).
EXECUTABLES = ['arm-kinematics', *(spec.executable for spec in NODES)]
SRV_FILES = sorted((REPO / 'arm_kinematics_interfaces' / 'srv').glob('*.srv'))
CONSTANT = re.compile(r'^\s*(u?int\d+|float\d+)\s+([A-Z][A-Z0-9_]*)\s*=\s*(\S+)')


def test_package_in_ament_index():
    prefix = Path(get_package_prefix(PACKAGE))
    assert (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    assert Path(get_package_share_directory(PACKAGE)) == prefix / 'share' / PACKAGE


@pytest.mark.parametrize('name', ['package.xml', 'config/arm.yaml', 'rviz/arm.rviz'])
def test_share_file_installed(name):
    installed = Path(get_package_share_directory(PACKAGE)) / name
    assert installed.is_file()
    assert filecmp.cmp(installed, REPO / name, shallow=False), f'{installed} is stale'


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_console_executable_installed(exe):
    path = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / exe
    assert path.is_file() and os.access(path, os.X_OK), f'{path} missing or not executable'
    shebang = path.read_text().splitlines()[0]
    assert shebang.startswith('#!')
    assert Path(shebang[2:].split()[0]).parent == Path(sys.prefix) / 'bin', \
        f'{path} does not run with this venv: {shebang}'


def srv_constants(srv_file):
    """Return the constants of the request and the response part of a .srv file."""
    parts = [{}, {}]
    part = 0
    for line in srv_file.read_text().splitlines():
        if line.strip() == '---':
            part = 1
        elif match := CONSTANT.match(line):
            kind, name, value = match.groups()
            parts[part][name] = float(value) if kind.startswith('float') else int(value, 0)
    return parts


def test_solve_ik_imports_with_constants():
    from arm_kinematics_interfaces.srv import SolveIK
    _, response = srv_constants(REPO / 'arm_kinematics_interfaces/srv/SolveIK.srv')
    assert {'SUCCESS', 'NOT_FINITE', 'OUT_OF_REACH', 'JOINT_LIMITS'} <= response.keys()
    for name, value in response.items():
        assert getattr(SolveIK.Response, name) == value, name


@pytest.mark.parametrize('srv_file', SRV_FILES, ids=[f.stem for f in SRV_FILES])
def test_interface_installed_with_constants(srv_file):
    srv = getattr(importlib.import_module('arm_kinematics_interfaces.srv'), srv_file.stem)
    for cls, constants in zip((srv.Request, srv.Response), srv_constants(srv_file)):
        for name, value in constants.items():
            assert getattr(cls, name) == value, f'{srv_file.stem} {cls.__name__}.{name}'
        cls()  # loads the type support
