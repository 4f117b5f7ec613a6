"""
sysid_node with model rigid-body over real DDS: the live whole-arm fit, its torque plot, requests.

The rigid-body mock (its default plant) runs as its own process in simulated time at 10x; the
test drives it through the whole arm's excitation over joint_trajectory_controller and reads
sysid/rigid_body_estimates and sysid/torque. A real 6-joint arm, the Staubli TX40 (test/data,
its NOTICE there), is fitted from a bag of its log and from the same samples replayed live.
"""

import dataclasses
import json
import pathlib

from action_msgs.msg import GoalStatus
from arm_kinematics.core.monitor import COMMAND_TRANSIT_S
from arm_kinematics.core.names import (
    JOINT_STATES_TOPIC, SYSID_FIT_SERVICE, SYSID_RIGID_BODY_TOPIC, SYSID_RUN_ACTION,
    SYSID_TORQUE_TOPIC, TRAJECTORY_TOPIC)
from arm_kinematics.identification import experiments as ex, model_file
from arm_kinematics.identification.excitation import default_cache, whole_arm_excitation
from arm_kinematics.logs.joint_log import read_csv, read_log, write_bag
from arm_kinematics.nodes.sysid_node import ESTIMATES_QOS, SysIdNode, TORQUE_QOS
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import COMMAND_QOS, JOINT_STATE_QOS
from arm_kinematics.ros.messages import time_message, trajectory_message
from arm_kinematics_interfaces.action import RunExperiments
from arm_kinematics_interfaces.msg import RigidBodyEstimates, TorqueComparison
from arm_kinematics_interfaces.srv import FitDynamics
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import DEADLINE_S
import scipy.signal
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

CARRYING = 0.05               # [N m] RMS: joints whose torque error is held to the bound
LIVE_ERROR = 0.02             # live fit's torque RMSE / RMS over the latest 10 s, noiseless
REAL_TIME_FACTOR = 10.0       # the mock's simulated seconds per wall second
# The TX40 as bench/tx40_bench.py scores it: fitted on 0-5.5 s, predicted 5.5-7.5 s, the error's
# RMS over the RMS of the torque low-passed at 25 Hz on 5.6-7.4 s, within FIGAROH's published
# pipeline's on every joint.
DATA = pathlib.Path(__file__).resolve().parent / 'data'
TX40_URDF = DATA / 'tx40_mdh_modified.urdf'
TX40_TRANSMISSION = DATA / 'staubli_tx40_transmission.yaml'
TX40_DECIMATION = 5           # every 5th sample of the 2.5 kHz cut: 500 Hz, 2750 to fit
TX40_START = 1.0              # [s] added to the log's times: a zero stamp is 'now' to the node
FIT_END, PREDICT_END, SCORED = 5.5, 7.5, (5.6, 7.4)    # [s] in the log's times
REFERENCE_HZ = 25.0
FIGAROH = np.array([0.075, 0.066, 0.128, 0.120, 0.396, 0.262])
SAME_STDERRS = 1e-6          # log_path's fit against sysid fit's, in its stderr
LIVE_STDERRS = 1.0            # the live fit's base parameters within this many of the CLI's stderr
REPLAY_CHUNK = 50             # samples published before waiting for the node to have them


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


def held_out_error(identified, values: np.ndarray, log, reference: np.ndarray) -> tuple:
    """Score a fit's base parameters as bench/tx40_bench.py: (ratio per joint, rows predicted)."""
    fit = dataclasses.replace(identified.fit, values=np.asarray(values))
    held = (log.times >= TX40_START + FIT_END) & (log.times < TX40_START + PREDICT_END)
    predicted = dataclasses.replace(identified, fit=fit).predict(log.rows(held))
    times = log.times[held] - TX40_START
    scored = (times >= SCORED[0]) & (times <= SCORED[1])
    good = scored & np.all(np.isfinite(predicted), axis=1)
    error = predicted[good] - reference[held][good]
    rms = np.sqrt(np.mean(reference[held][good] ** 2, axis=0))
    return np.sqrt(np.mean(error ** 2, axis=0)) / rms, good.sum() / scored.sum()


@pytest.mark.slow             # two fits of the real arm, the CLI's and the node's, ~5 s CPU each
def test_a_six_joint_arm_is_fitted_from_its_bag_and_live_as_sysid_fit_fits_it(ros, tmp_path,
                                                                              children):
    """
    The TX40 through sysid_node: log_path's fit is the CLI's; the live fit of a replay, close.

    The bag: the test/data cut decimated to 500 Hz (every TX40_DECIMATION-th sample), 0-5.5 s,
    written by the package's write_bag. The node gets it as log_path and then the same samples
    live on /joint_states (stamped with their times, TX40_START on), in chunks, each waited for
    (a reliable subscription, by qos_overrides), then fits every publish_period. ``arm-kinematics
    sysid fit`` of the bag with --urdf and --transmission, in its own process meanwhile, is the
    independent reference: log_path's estimates equal it (within SAME_STDERRS of its standard
    errors), the live ones (the live fit takes log_path's window and Coulomb model) lie within
    LIVE_STDERRS, and both predict 5.5-7.5 s within FIGAROH's figures. The experiments, which
    drive the packaged arm, are refused.
    """
    full = read_csv(DATA / 'staubli_tx40.csv')
    log = full.rows(np.arange(0, len(full), TX40_DECIMATION))
    log = dataclasses.replace(log, times=log.times + TX40_START)
    bag, saved = tmp_path / 'tx40', tmp_path / 'tx40.yaml'
    write_bag(log.rows(log.times < TX40_START + FIT_END), bag)
    cli = Child(['arm-kinematics', 'sysid', 'fit', bag, '--model', 'rigid-body', '--urdf',
                 TX40_URDF, '--transmission', TX40_TRANSMISSION, '--save', saved, '--json'])
    children.append(cli)
    estimates = ros.collect(RigidBodyEstimates, SYSID_RIGID_BODY_TOPIC, ESTIMATES_QOS)
    torques = ros.collect(TorqueComparison, SYSID_TORQUE_TOPIC, TORQUE_QOS)
    node = start_sysid(ros, use_sim_time=False, publish_period=0.0, urdf_path=str(TX40_URDF),
                       transmission_path=str(TX40_TRANSMISSION), log_path=str(bag),
                       **{'qos_overrides./joint_states.subscription.reliability': 'reliable'})
    assert ros.spin_until(lambda: estimates)
    fitted = estimates[0]
    names = [f'joint_{k}' for k in range(1, 7)]
    assert cli.wait(10 * DEADLINE_S) and cli.returncode == 0, cli.stderr()
    offline = json.loads(cli.stdout())
    values = np.array([p['value'] for p in offline['base_parameters']])
    stderr = np.array([p['stderr'] for p in offline['base_parameters']])
    assert fitted.joint_names == names and len(fitted.values) == len(values)
    same = np.abs(np.array(fitted.values) - values) / stderr     # one computation, twice
    assert np.all(same <= SAME_STDERRS), same.max()

    replay = read_log(bag)                 # as the node read it: the bag's stamps
    publisher = ros.node.create_publisher(JointState, JOINT_STATES_TOPIC, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=REPLAY_CHUNK,
        reliability=ReliabilityPolicy.RELIABLE))
    ros.wait_for_subscribers(publisher)
    for start in range(0, len(replay), REPLAY_CHUNK):
        end = min(start + REPLAY_CHUNK, len(replay))
        for i in range(start, end):
            publisher.publish(JointState(
                header=Header(stamp=time_message(replay.times[i])), name=names,
                position=replay.position[i].tolist(), effort=replay.effort[i].tolist()))
        assert ros.spin_until(lambda: len(node.window) >= end), (len(node.window), end)
    assert node.set_parameters([Parameter('publish_period', value=0.2)])[0].successful

    def live_of_every_sample() -> bool:
        return len(estimates) > 1 and estimates[-1].samples == len(replay)
    assert ros.spin_until(live_of_every_sample)
    live = estimates[-1]
    assert live.joint_names == names
    apart = np.abs(np.array(live.values) - values) / stderr
    print(f'\nTX40 against sysid fit, in its stderr: log_path fit at most {same.max():.1e}; '
          f'live fit at most {apart.max():.2f}, median {np.median(apart):.2f}')
    assert np.all(apart <= LIVE_STDERRS), apart

    identified = model_file.load_model(saved)
    b, a = scipy.signal.butter(4, REFERENCE_HZ, fs=1.0 / np.median(np.diff(full.times)))
    reference = scipy.signal.filtfilt(b, a, full.effort, axis=0)[::TX40_DECIMATION]
    for label, message in (('log_path', fitted), ('live', live)):
        ratio, predicted = held_out_error(identified, message.values, log, reference)
        print(f'TX40 {label} fit, held out: '
              + ' / '.join(f'{100 * r:.1f}' for r in ratio) + ' % (FIGAROH '
              + ' / '.join(f'{100 * r:.1f}' for r in FIGAROH) + f'), {predicted:.1%} predicted')
        assert np.all(ratio <= FIGAROH) and predicted >= 0.95, (label, ratio, predicted)
    assert ros.spin_until(lambda: torques and torques[-1].header.stamp == live.header.stamp)
    plot = torques[-1]
    assert plot.joint_names == names and np.all(np.isfinite(plot.predicted))
    answer = ros.call_action(ros.action_client(RunExperiments, SYSID_RUN_ACTION),
                             RunExperiments.Goal())
    assert answer.status == GoalStatus.STATUS_ABORTED and (
        'the experiments drive the arm of the arm parameters' in answer.result.message), (
        answer.result.message)
