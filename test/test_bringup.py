"""The bring-up: arm-kinematics up over real DDS; launch/arm.launch.py against its description."""

import importlib.util
import pathlib
import signal
import sys
import types

from arm_kinematics import bringup
from arm_kinematics.ros.child import Child
from arm_kinematics_interfaces.srv import SolveIK
from geometry_msgs.msg import Point, PoseStamped
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, REPO

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

LAUNCH_FILE = REPO / 'launch' / 'arm.launch.py'
SHARE = REPO / 'install' / 'arm_kinematics' / 'share' / 'arm_kinematics'


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_up_brings_the_arm_up_and_stops_it_cleanly(ros, children, signum):
    up = Child([INSTALL_LIB / 'arm-kinematics', 'up'])
    children.append(up)
    poses = ros.collect(PoseStamped, 'ee_pose')
    # Five nodes load at once (motion_node's planner alone imports toppra, scipy, matplotlib).
    assert ros.spin_until(lambda: poses, 3 * DEADLINE_S), up.stderr()
    answer = ros.call(ros.client(SolveIK, 'solve_ik'),
                      SolveIK.Request(target=Point(x=0.25, y=0.05, z=0.05)))
    assert answer.success
    started = {spec.name for spec in bringup.NODES}
    assert ros.spin_until(lambda: started <= set(ros.node.get_node_names()), 3 * DEADLINE_S)
    code = up.stop(signum)
    assert code == 0, up.stderr()
    assert 'Traceback' not in up.stderr()
    assert ros.spin_until(lambda: not {s.name for s in bringup.NODES} & set(
        ros.node.get_node_names()), DEADLINE_S), 'nodes left running'


def test_up_without_the_mock_starts_the_rest_only():
    specs = bringup.nodes(use_mock=False)
    assert [s.name for s in specs] == ['fk_node', 'ik_node', 'sysid_node', 'motion_node']
    args = bringup.ros_arguments(specs[0], SHARE, use_sim_time=True, namespace='arm')
    assert args[:4] == ['-r', '__node:=fk_node', '-r', '__ns:=/arm']
    assert args[-2:] == ['-p', 'use_sim_time:=true']
    assert args[args.index('--params-file') + 1] == str(SHARE / bringup.ARM_CONFIG)


class FakeLaunch:
    """Stand-ins for launch and launch_ros (no wheels): they record what the file builds."""

    def __init__(self, values: dict) -> None:
        self.values = values
        self.nodes: list[dict] = []
        self.arguments: dict = {}

    def modules(self) -> dict:
        fake = self
        launch = types.ModuleType('launch')
        actions = types.ModuleType('launch.actions')
        substitutions = types.ModuleType('launch.substitutions')
        launch_ros = types.ModuleType('launch_ros')
        ros_actions = types.ModuleType('launch_ros.actions')
        launch.LaunchDescription = lambda entities: list(entities)

        class DeclareLaunchArgument:

            def __init__(self, name, default_value, description):
                fake.arguments[name] = (default_value, description)

        class OpaqueFunction:

            def __init__(self, function):
                self.function = function

        class LaunchConfiguration:

            def __init__(self, name):
                self.name = name

            def perform(self, context):
                return fake.values.get(self.name, fake.arguments[self.name][0])

        actions.DeclareLaunchArgument = DeclareLaunchArgument
        actions.OpaqueFunction = OpaqueFunction
        substitutions.LaunchConfiguration = LaunchConfiguration
        ros_actions.Node = lambda **kwargs: fake.nodes.append(kwargs) or kwargs
        return {'launch': launch, 'launch.actions': actions, 'launch.substitutions': substitutions,
                'launch_ros': launch_ros, 'launch_ros.actions': ros_actions}

    def run(self, monkeypatch) -> None:
        for name, module in self.modules().items():
            monkeypatch.setitem(sys.modules, name, module)
        spec = importlib.util.spec_from_file_location('arm_launch', LAUNCH_FILE)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        for entity in module.generate_launch_description():
            if hasattr(entity, 'function'):
                entity.function(context=None)


OTHER_VALUES = {'use_mock': 'false', 'use_sim_time': 'true', 'namespace': 'arm',
                'arm_config': '/my/arm.yaml'}


@pytest.mark.parametrize('values', [{}, OTHER_VALUES], ids=['defaults', 'others'])
def test_the_launch_file_starts_what_the_description_says(monkeypatch, values):
    fake = FakeLaunch(values)
    fake.run(monkeypatch)
    assert fake.arguments == {name: (default, text)
                              for name, (default, text) in bringup.ARGUMENTS.items()}
    use_mock = bringup.as_bool(values.get('use_mock', 'true'))
    sim = bringup.as_bool(values.get('use_sim_time', 'false'))
    share = pathlib.Path(SHARE)
    expected = [{'package': 'arm_kinematics', 'executable': s.executable, 'name': s.name,
                 'namespace': values.get('namespace', ''),
                 'parameters': [*bringup.parameter_files(s, share, values.get('arm_config')),
                                {'use_sim_time': sim}],
                 'remappings': list(s.remappings), 'output': 'screen'}
                for s in bringup.nodes(use_mock)]
    assert fake.nodes == expected


def test_the_launch_file_is_installed():
    assert (SHARE / 'launch' / 'arm.launch.py').is_file()
