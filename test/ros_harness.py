"""Paths and deadlines shared by the node tests (the session is arm_kinematics.ros.session)."""

import pathlib

from arm_kinematics.ros.session import DEADLINE_S  # noqa: F401 (the tests' deadline [s])

REPO = pathlib.Path(__file__).resolve().parents[1]
INSTALL_LIB = REPO / 'install' / 'arm_kinematics' / 'lib' / 'arm_kinematics'
