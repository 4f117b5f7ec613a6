"""ament_python package arm_kinematics: kinematics, identification and a mock arm."""

from glob import glob
import os
import sys

from setuptools import find_packages, setup

# The nodes' console scripts come from the bring-up's one list of nodes. arm_kinematics.bringup
# imports only the standard library and core.names (test_setup_py_needs_no_third_party_import),
# so it loads at build time, from this source tree whatever the cwd.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from arm_kinematics.bringup import console_scripts, PACKAGE  # noqa: E402, I100

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/rviz', glob('rviz/*.rviz')),
        ('share/' + PACKAGE + '/msg_examples', glob('msg_examples/*.yaml')),
        ('share/' + PACKAGE + '/msg_examples/mock_log', glob('msg_examples/mock_log/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='arm_kinematics maintainers',
    maintainer_email='maintainers@arm-kinematics.dev',
    description='FK, closed-form IK, system identification and a mock 5-joint arm.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'arm-kinematics = arm_kinematics.cli.main:main',
            *console_scripts(),
        ],
    },
)
