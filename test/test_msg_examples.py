"""msg_examples/: each YAML fills its ROS type as is, and means what its comment says."""

import pathlib

from arm_kinematics.core import kinematics
from arm_kinematics.core.config import default_config
from arm_kinematics.core.joint_state import select_positions
from arm_kinematics.ros.messages import set_message_fields
from arm_kinematics_interfaces.action import RunExperiments
from arm_kinematics_interfaces.srv import ComputeFK, FitDynamics, SolveIK, SolvePoseIK
import numpy as np
import pytest
from sensor_msgs.msg import JointState
import yaml

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / 'msg_examples'
ARM = default_config()
TYPES = {
    'solve_ik_request.yaml': SolveIK.Request,
    'solve_ik_pose_request.yaml': SolvePoseIK.Request,
    'compute_fk_request.yaml': ComputeFK.Request,
    'fit_dynamics_request.yaml': FitDynamics.Request,
    'run_experiments_goal.yaml': RunExperiments.Goal,
    'joint_state.yaml': JointState,
}


def load(name):
    return set_message_fields(TYPES[name](), yaml.safe_load((EXAMPLES / name).read_text()))


def test_every_example_is_covered():
    assert {p.name for p in EXAMPLES.glob('*.yaml')} == set(TYPES)


@pytest.mark.parametrize('name', sorted(TYPES))
def test_example_fills_its_type(name):
    assert isinstance(load(name), TYPES[name])


def test_unknown_fields_are_refused():
    with pytest.raises(ValueError, match="no field 'targget'"):
        set_message_fields(SolveIK.Request(), {'targget': {'x': 1.0}})


def test_examples_describe_one_reachable_configuration():
    ik_request = load('solve_ik_request.yaml')
    target = (ik_request.target.x, ik_request.target.y, ik_request.target.z)
    assert kinematics.ik(target, ARM, pitch=ik_request.pitch, roll=ik_request.roll).ok
    fk_request = load('compute_fk_request.yaml')
    q = select_positions(fk_request.joint_names, fk_request.positions, ARM.joint_names)
    state = load('joint_state.yaml')
    np.testing.assert_array_equal(select_positions(state.name, state.position, ARM.joint_names), q)
    pose = load('solve_ik_pose_request.yaml').target.pose
    position, quaternion = kinematics.fk_position_quaternion(q, ARM)
    p, o = pose.position, pose.orientation
    np.testing.assert_allclose([p.x, p.y, p.z], position, atol=1e-15)
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], quaternion, atol=1e-15)


def test_the_fit_example_names_the_packaged_log():
    request = load('fit_dynamics_request.yaml')
    assert request.log_path == 'package://arm_kinematics/msg_examples/mock_log'
    assert (EXAMPLES / 'mock_log').is_dir()
    assert request.method in ('ls', 'experiments')
