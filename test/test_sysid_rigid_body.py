"""
sysid_node with model rigid-body over real DDS: the live whole-arm fit, its torque plot, requests.

The rigid-body mock (its default plant) runs as its own process in simulated time at 10x; the
test drives it through the whole arm's excitation over joint_trajectory_controller and reads
sysid/rigid_body_estimates and sysid/torque.
"""

from arm_kinematics.core.monitor import COMMAND_TRANSIT_S
from arm_kinematics.core.names import (
    JOINT_STATES_TOPIC, SYSID_FIT_SERVICE, SYSID_RIGID_BODY_TOPIC, SYSID_TORQUE_TOPIC,
    TRAJECTORY_TOPIC)
from arm_kinematics.identification import experiments as ex
from arm_kinematics.identification.excitation import default_cache, whole_arm_excitation
from arm_kinematics.nodes.sysid_node import ESTIMATES_QOS, SysIdNode, TORQUE_QOS
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
from arm_kinematics.ros.messages import trajectory_message
from arm_kinematics_interfaces.msg import RigidBodyEstimates, TorqueComparison
from arm_kinematics_interfaces.srv import FitDynamics
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import DEADLINE_S
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

CARRYING = 0.05               # [N m] RMS: joints whose torque error is held to the bound
LIVE_ERROR = 0.02             # live fit's torque RMSE / RMS over the latest 10 s, noiseless
REAL_TIME_FACTOR = 10.0       # the mock's simulated seconds per wall second


def start_sysid(ros, **parameters):
    parameters = {'use_sim_time': True, 'publish_period': 0.5, 'model': 'rigid-body',
                  'min_samples': 200, **parameters}
    return ros.add_node(SysIdNode, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def test_the_live_rigid_body_fit_predicts_the_arm_it_watches(ros):
    """Two periods of the whole arm's excitation: the live fit's torque follows the measured."""
    mock = Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p',
                      f'real_time_factor:={REAL_TIME_FACTOR}')
    try:
        start_sysid(ros)
        estimates = ros.collect(RigidBodyEstimates, SYSID_RIGID_BODY_TOPIC, ESTIMATES_QOS)
        torques = ros.collect(TorqueComparison, SYSID_TORQUE_TOPIC, TORQUE_QOS)
        states = ros.collect(JointState, JOINT_STATES_TOPIC, JOINT_STATE_QOS)
        assert ros.spin_until(lambda: len(states) > 10)
        last = states[-1].header.stamp
        design = whole_arm_excitation(seed=0, cache=default_cache())
        # Started as the package's senders start theirs, COMMAND_TRANSIT_S of wall time on: a
        # trajectory arriving after its first point would join in progress, with a jump.
        plan = ex.excitation_plan(design, ex.ExperimentSettings(), last.sec + last.nanosec * 1e-9
                                  + REAL_TIME_FACTOR * COMMAND_TRANSIT_S)
        publisher = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
        ros.wait_for_subscribers(publisher)
        publisher.publish(trajectory_message(plan, list(states[-1].name)))
        end = plan.start + plan.times[-1]

        def done() -> bool:
            return bool(torques) and torques[-1].times[-1] >= end - 1.0
        assert ros.spin_until(done, 10 * DEADLINE_S)
    finally:
        mock.stop()
    latest = estimates[-1]
    # 42 base parameters of the arm and its drives, and a torque bias per joint (issue 18)
    assert latest.model == 'rigid-body' and len(latest.values) == 47
    assert len(latest.combinations) == len(latest.stderr) == 47
    assert np.all(np.isfinite(latest.values)) and latest.samples > 1000
    plot = torques[-1]
    assert plot.model == 'rigid-body' and len(plot.times) <= 500
    joints = len(plot.joint_names)
    measured = np.array(plot.measured).reshape(-1, joints)
    predicted = np.array(plot.predicted).reshape(-1, joints)
    rows = np.all(np.isfinite(predicted), axis=1)
    error = np.sqrt(np.mean((measured[rows] - predicted[rows]) ** 2, axis=0))
    rms = np.sqrt(np.mean(measured[rows] ** 2, axis=0))
    print('\nlive rigid-body fit, the latest 10 s of torque: RMSE / RMS '
          + ', '.join(f'{n} {e:.2%}' for n, e in zip(plot.joint_names, error / rms)))
    assert np.all((error / rms)[rms >= CARRYING] < LIVE_ERROR), error / rms


def test_fit_dynamics_answers_the_rigid_body_or_why_not(ros, tmp_path):
    start_sysid(ros, publish_period=0.0)
    client = ros.node.create_client(FitDynamics, SYSID_FIT_SERVICE)
    response = ros.call(client, FitDynamics.Request(model='rigid-body', method='ls'))
    assert not response.success and 'per-joint model only' in response.message
    response = ros.call(client, FitDynamics.Request(model='spline'))
    assert not response.success and "unknown model 'spline'" in response.message
    response = ros.call(client, FitDynamics.Request(
        model='rigid-body', log_path=str(tmp_path / 'absent.mcap')))
    assert not response.success and 'absent.mcap' in response.message
