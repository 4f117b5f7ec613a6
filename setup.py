"""ament_python package arm_kinematics: kinematics, identification and a mock arm."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'arm_kinematics'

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
            'fk_node = arm_kinematics.nodes.fk_node:main',
            'ik_node = arm_kinematics.nodes.ik_node:main',
            'mock_hardware = arm_kinematics.nodes.mock_hardware:main',
            'sysid_node = arm_kinematics.nodes.sysid_node:main',
        ],
    },
)
