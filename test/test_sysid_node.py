"""
sysid_node over real DDS: experiments on the mock, live estimates, fits of logs, bad input.

The mock runs in simulated time at REAL_TIME_FACTOR (the sysid node in sim time too): in the
harness, or for the long runs as its own process (in the test's process its physics would hold
the interpreter lock against the node's worker threads). Its true dynamics are read back over
DDS from its read-only ``dynamics.*`` parameters. The experiments are an action, sent by the
probe node (RosSession.send_goal, call_action). The figures the experiments test prints
(pytest -s) are the ones quoted in the sysid reports.
"""

import dataclasses
import math
import pathlib
import signal

from action_msgs.msg import GoalStatus
from arm_kinematics.core.config import default_config
from arm_kinematics.core.names import (
    SYSID_ESTIMATES_TOPIC, SYSID_FIT_SERVICE, SYSID_NODE, SYSID_PHASE_TOPIC, SYSID_RUN_ACTION,
    TRAJECTORY_TOPIC)
from arm_kinematics.dynamics.per_joint import (
    ArmDynamics, load_dynamics, PARAMETER_NAMES, PerJointPlant)
from arm_kinematics.dynamics.simulation import ControlMode
from arm_kinematics.identification import experiments as ex
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.identification.per_joint import fit_log, INITIAL_WINDOW
from arm_kinematics.logs.joint_log import read_log, write_bag
from arm_kinematics.nodes.sysid_node import ESTIMATES_QOS, SysIdNode
from arm_kinematics.ros.child import Child
from arm_kinematics.ros.common import COMMAND_QOS
from arm_kinematics.ros.messages import trajectory_message
from arm_kinematics.ros.mock_truth import read_truth
from arm_kinematics_interfaces.action import RunExperiments
from arm_kinematics_interfaces.msg import DynamicsEstimates
from arm_kinematics_interfaces.srv import FitDynamics
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import Parameter
from reference import excitation_log
from ros_harness import DEADLINE_S, mock_arguments, start_mock
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

ARM = default_config()
TX40 = pathlib.Path(__file__).resolve().parent / 'data'    # a 6-joint arm's URDF and drives
NAMES = list(ARM.joint_names)
RUN_DEADLINE_S = 20 * DEADLINE_S      # a whole run of the experiments (about 45 s simulated)
# An installed node's start until it answers a goal: 30 s were too few once beside other
# workers and busy loops (its imports, DDS discovery).
START_DEADLINE_S = 10 * DEADLINE_S
# The noise: sigma_theta, and the velocity's and torque's.
NOISE = {'noise_position': 1e-4, 'noise_velocity': 1e-3, 'noise_effort': 1e-3}
# Tolerances achieved at the mock's 100 Hz joint states. Relative for I and B, absolute for G
# [N m]. Least squares: its error is the 100 Hz sampling of a 1 kHz simulation (noiseless) and
# the noise. Experiments: G and B exact but for the noise; I carries the method's own bias.
# The least-squares table: within 1 % on an idle machine, 1.4 % at most with three busy loops
# beside it (it reached 3-25 % while the run's trajectories came late and joined in progress,
# in sim time at x10; they now start a wall-time transit later: core.monitor.StreamPace).
LS_TOLERANCE = {'noiseless': (0.02, 5e-4), 'noisy': (0.02, 2e-3)}
EXPERIMENT_TOLERANCE = {'noiseless': (1e-3, 1e-6), 'noisy': (0.02, 1e-3)}
BIAS_SPREAD = 0.5     # I by the experiments: within this share of its predicted bias;
Z = 3.0               # the experiments: within their tolerance plus this many reported stderrs
PHASES = (['hold', ''] * 3 + ['velocity', ''] * 2 + ['torque_step', ''] * 2
          + ['excitation', ''])


def start_sysid(ros, **parameters):
    """Start sysid_node in the harness, in sim time, fitting on the timer only when asked."""
    parameters = {'use_sim_time': True, 'publish_period': 0.0, **parameters}
    return ros.add_node(SysIdNode, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def await_the_arm(ros, node) -> None:
    """
    Wait until ``node`` has a joint state of the mock started as a process (not yet running).

    A goal's sample_timeout (5 s of wall time) runs from its acceptance, and on a busy machine
    the mock's process took longer than that to start.
    """
    assert ros.spin_until(lambda: len(node.window) > 0, 3 * DEADLINE_S)


def await_the_installed_node(ros) -> None:
    """
    Wait until the installed sysid_node answers a parameter call (session.call resends).

    A goal sent as soon as the action server shows up was lost twice on a busy machine: the
    server had not yet matched the probe's response reader (as session.call describes), and
    send_goal does not resend. Once the node answers, it has discovered the probe's endpoints.
    """
    assert ros.get_parameters(SYSID_NODE, ['use_sim_time'], START_DEADLINE_S)


def changes(values: list) -> list:
    """Return ``values`` without repeats in a row (the phases a feedback stream went through)."""
    return [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def true_dynamics(ros) -> ArmDynamics:
    """Read the running mock's true dynamics over DDS (its read-only parameters)."""
    client = ros.node.create_client(GetParameters, '/mock_hardware/get_parameters')
    names = list(PerJointPlant().parameters())
    response = ros.call(client, GetParameters.Request(names=names))
    return ArmDynamics.from_parameters(
        {name: value.double_array_value.tolist() for name, value in zip(names, response.values)})


def table(estimates: DynamicsEstimates) -> np.ndarray:
    """(joints, 4) of I, B, gc, gs from a DynamicsEstimates message."""
    return np.array([[getattr(joint, name) for name in PARAMETER_NAMES[:4]]
                     for joint in estimates.joints])


def errors_scale(estimates: DynamicsEstimates, truth: ArmDynamics) -> np.ndarray:
    """(joints, 4): the reported standard errors, relative for I and B as :func:`errors`."""
    stderr = np.array([[getattr(joint, name + '_stderr') for name in PARAMETER_NAMES[:4]]
                       for joint in estimates.joints])
    stderr[:, :2] /= truth.as_array()[:, :2]
    return stderr


def errors(estimates: np.ndarray, truth: ArmDynamics) -> np.ndarray:
    """(joints, 4): relative errors of I and B, absolute errors of gc and gs [N m]."""
    true = truth.as_array()[:, :4]
    out = estimates - true
    out[:, :2] /= true[:, :2]
    return out


def assert_within_tolerances(by_experiments: np.ndarray, by_ls: np.ndarray, stderr: np.ndarray,
                             truth: ArmDynamics, case: str) -> None:
    """
    Assert both tables' errors (:func:`errors`) within the tolerances of ``case``.

    ``stderr``: the experiments' standard errors as :func:`errors_scale`; their I is allowed its
    predicted bias (B/I x window/2) within BIAS_SPREAD. Also test_runner's, for the runner alone.
    """
    bias = np.array(truth.damping) / np.array(truth.inertia) * INITIAL_WINDOW / 2.0
    assert np.all(np.abs(by_experiments[:, 0] - bias) < BIAS_SPREAD * bias + Z * stderr[:, 0]), (
        by_experiments[:, 0], bias, stderr[:, 0])
    relative, absolute = EXPERIMENT_TOLERANCE[case]
    limit = np.array([relative, relative, absolute, absolute]) + Z * stderr
    assert np.all(np.abs(by_experiments[:, 1:]) < limit[:, 1:]), (by_experiments, limit)
    relative, absolute = LS_TOLERANCE[case]
    assert np.all(np.abs(by_ls[:, :2]) < relative), by_ls[:, :2]
    assert np.all(np.abs(by_ls[:, 2:]) < absolute), by_ls[:, 2:]


@pytest.mark.parametrize('case', ['noiseless', 'noisy'])
def test_run_experiments_recovers_the_mocks_true_parameters(ros, tmp_path, case):
    """
    Both tables against the truth, noiseless and with the issue's noise, at 100 Hz.

    The bag written is the recording: fitting it again gives the same experiments table, and
    the phases announced on sysid/phase and in the goal's feedback came in the schedule's
    order, the feedback's progress growing to 1.
    """
    mock = Child.node('mock_hardware', *mock_arguments(**(NOISE if case == 'noisy' else {})))
    try:
        await_the_arm(ros, start_sysid(ros))
        phases = ros.collect(String, SYSID_PHASE_TOPIC, COMMAND_QOS)
        feedback = []
        bag = tmp_path / 'run'
        answer = ros.call_action(ros.action_client(RunExperiments, SYSID_RUN_ACTION),
                                 RunExperiments.Goal(excitation=True, record_path=str(bag)),
                                 feedback.append, RUN_DEADLINE_S)
        response = answer.result
        assert response.success, response.message
        truth = true_dynamics(ros)
    finally:
        mock.stop()           # its own clean exit is test_mock_hardware's to check
    assert answer.status == GoalStatus.STATUS_SUCCEEDED
    assert ros.spin_until(lambda: len(phases) >= len(PHASES))
    assert [p.data for p in phases] == PHASES
    assert ros.spin_until(lambda: feedback and feedback[-1].progress == 1.0)
    assert changes([f.phase for f in feedback]) == [''] + PHASES
    for field in ('progress', 'elapsed', 'samples'):
        values = [getattr(f, field) for f in feedback]
        assert values == sorted(values), field
    assert len(feedback) > len(PHASES) and feedback[-1].samples > 1000   # periodic ones too
    assert [j.joint_name for j in response.experiments.joints] == NAMES
    assert response.experiments.method == 'experiments'
    assert response.least_squares.method == 'ls'
    experiments = table(response.experiments)
    by_experiments = errors(experiments, truth)
    by_ls = errors(table(response.least_squares), truth)
    print(f'\nrun_experiments on the {case} mock (100 Hz), errors: I, B relative; gc, gs [N m]')
    for name, e, f in zip(NAMES, by_experiments, by_ls):
        print(f'  {name:<12} experiments {e[0]:+.2%} {e[1]:+.3%} {e[2]:+.1e} {e[3]:+.1e}   '
              f'ls {f[0]:+.2%} {f[1]:+.2%} {f[2]:+.1e} {f[3]:+.1e}')
    print('  experiments I stderr: ' + ' '.join(
        f'{j.inertia_stderr / i:.2%}' for j, i in zip(response.experiments.joints,
                                                      truth.inertia)))
    assert_within_tolerances(by_experiments, by_ls, errors_scale(response.experiments, truth),
                             truth, case)
    recorded = read_log(bag)
    assert {'hold', 'velocity', 'torque_step', 'excitation'} <= set(recorded.phase)
    again = fit_log(recorded, 'experiments')        # as the node fits it (gap_factor 0)
    np.testing.assert_allclose([[again[n][p].value for p in PARAMETER_NAMES[:4]]
                                for n in NAMES], experiments, rtol=1e-9, atol=1e-12)


def assert_the_derivations_shoulder(estimate: dict, truth: ArmDynamics) -> None:
    """
    Assert the shoulder's I, B, gc by the experiments (``estimate``) those of doc/derivation.md.

    ``truth``: the rigid body's per-joint equivalent, which has doc/derivation.md's gc and I; the
    experiments' I is allowed its predicted bias. Also test_runner's, for the runner alone.
    """
    index = NAMES.index('shoulder')
    assert truth.gravity_cos[index] == pytest.approx(-0.882, rel=1e-8)
    assert truth.inertia[index] == pytest.approx(0.052051, rel=1e-8)
    assert estimate['gravity_cos'] == pytest.approx(truth.gravity_cos[index], abs=1e-3)
    assert estimate['damping'] == pytest.approx(truth.damping[index], rel=1e-3)
    bias = truth.damping[index] / truth.inertia[index] * INITIAL_WINDOW / 2.0
    assert estimate['inertia'] / truth.inertia[index] - 1 == pytest.approx(bias, rel=BIAS_SPREAD)


def test_the_derivations_protocol_on_the_rigid_body_gives_the_derivations_shoulder(ros):
    """
    Run doc/derivation.md's experiments on the shoulder alone, the others held (effort_joints).

    On the physical arm that gives |G| 0.882 N m, B 0.079994 N m s/rad and I = M_11 + armature
    0.052051 kg m^2 (plus the method's own bias).
    """
    mock = Child.node('mock_hardware', *mock_arguments(**{'dynamics.model': 'rigid_body'}))
    try:
        await_the_arm(ros, start_sysid(ros))
        response = ros.call_action(ros.action_client(RunExperiments, SYSID_RUN_ACTION),
                                   RunExperiments.Goal(joints=['shoulder']),
                                   timeout=RUN_DEADLINE_S).result
        assert response.success, response.message
        truth = read_truth(ros, ARM).per_joint(ARM)
    finally:
        mock.stop()
    (shoulder,) = response.experiments.joints
    estimate = {name: getattr(shoulder, name) for name in PARAMETER_NAMES[:3]}
    print(f'\nrigid body, the shoulder alone: {estimate}')
    assert_the_derivations_shoulder(estimate, truth)


def test_estimates_of_the_live_window_follow_an_excitation(ros):
    """A probe excites the mock; the timer's window fits, published, reach the truth."""
    mock = start_mock(ros)
    start_sysid(ros, publish_period=0.2, min_samples=500)
    estimates = ros.collect(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, ESTIMATES_QOS)
    trajectories = ros.node.create_publisher(JointTrajectory, TRAJECTORY_TOPIC, COMMAND_QOS)
    ros.wait_for_subscribers(trajectories)
    settings = ex.ExperimentSettings(excitation_seconds=10.0)
    design = fourier_excitation(ARM, load_dynamics(), seed=2, start=mock.sim.q)
    plan = ex.excitation_plan(design, settings, mock.sim.time)
    trajectories.publish(trajectory_message(plan, NAMES))

    def stamp(message):
        return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9

    assert ros.spin_until(lambda: estimates and stamp(estimates[-1]) >= plan.end,
                          RUN_DEADLINE_S)
    latest = estimates[-1]
    assert latest.method == 'ls' and [j.joint_name for j in latest.joints] == NAMES
    assert all(j.samples > 1000 and j.r2 > 0.999 for j in latest.joints)
    assert all(math.isnan(j.coulomb) for j in latest.joints)        # not fitted
    e = errors(table(latest), true_dynamics(ros))
    relative, absolute = LS_TOLERANCE['noiseless']
    assert np.all(np.abs(e[:, :2]) < relative) and np.all(np.abs(e[:, 2:]) < absolute), e
    late = []                         # a late subscriber gets the latest (transient local)
    ros.node.create_subscription(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, late.append,
                                 ESTIMATES_QOS)
    assert ros.spin_until(lambda: late)


def test_a_window_that_cannot_be_fitted_yet_is_said_once_at_info_and_not_published(ros):
    logs = ros.collect(Log, '/rosout', 100)
    estimates = ros.collect(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, ESTIMATES_QOS)
    start_mock(ros)
    node = start_sysid(ros, window_samples=20, min_samples=12, publish_period=0.05)

    def warnings():
        return [log for log in logs if log.name == SysIdNode.NODE_NAME
                and log.level == Log.INFO and 'window not fitted yet: too few samples' in log.msg]

    assert ros.spin_until(lambda: warnings())
    fits = []                         # the window fits handed to the worker since

    def twenty_fits_done():
        if node.pending is not None and (not fits or node.pending is not fits[-1]):
            fits.append(node.pending)
        return len(fits) >= 20 and all(fit.done() for fit in fits)

    assert ros.spin_until(twenty_fits_done)    # 20 periods: said once, no estimates
    assert len(warnings()) == 1 and not estimates
    assert len(node.window) == 20


def test_fit_service_fits_a_log_or_the_window_and_names_what_is_wrong(ros, tmp_path):
    truth = load_dynamics()
    log = excitation_log(fourier_excitation(seed=3), truth, seconds=20.0, rate=1000.0)
    write_bag(log, tmp_path / 'bag')
    node = start_sysid(ros)
    client = ros.node.create_client(FitDynamics, SYSID_FIT_SERVICE)
    response = ros.call(client, FitDynamics.Request(log_path=str(tmp_path / 'bag')))
    assert response.success, response.message
    assert response.estimates.method == 'ls'
    e = errors(table(response.estimates), truth)
    assert np.all(np.abs(e[:, :2]) < 1e-3) and np.all(np.abs(e[:, 2:]) < 1e-6), e
    coulomb = ros.call(client, FitDynamics.Request(log_path=str(tmp_path / 'bag'),
                                                   coulomb=True))
    assert all(abs(j.coulomb) < 1e-6 for j in coulomb.estimates.joints)
    example = ros.call(client, FitDynamics.Request(
        log_path='package://arm_kinematics/msg_examples/mock_log'))    # installed to share/
    assert example.success and len(example.estimates.joints) == 5, example.message
    for request, words in [
            (FitDynamics.Request(log_path=str(tmp_path / 'absent')), 'no such file'),
            (FitDynamics.Request(log_path=str(tmp_path / 'bag'), topic='/other'),
             "no topic '/other'"),
            (FitDynamics.Request(log_path=str(tmp_path / 'bag'), method='nope'),
             "unknown method 'nope'"),
            (FitDynamics.Request(log_path=str(tmp_path / 'bag'), method='experiments'),
             'phase labels'),
            (FitDynamics.Request(log_path='msg_examples/mock_log'),   # where would that be?
             'give an absolute path or package://'),
            (FitDynamics.Request(log_path='package://no_such_package/log'),
             "package 'no_such_package' is not installed"),
            (FitDynamics.Request(), 'too few samples')]:      # no arm: an empty window
        response = ros.call(client, request)
        assert not response.success and words in response.message, response.message
    start_mock(ros)
    assert ros.spin_until(lambda: len(node.window) >= 500)
    window = ros.call(client, FitDynamics.Request())        # the arm at rest
    assert window.success, window.message
    for joint in window.estimates.joints:
        assert math.isnan(joint.inertia) and math.isnan(joint.damping)
        assert any('inertia: not identifiable' in w for w in joint.warnings)


def test_the_nodes_log_fits_cut_gaps_as_sysid_fit_does_unless_gap_factor_is_set(ros, tmp_path):
    """
    gap_factor 0 (the default): each fit's own gap, as ``sysid fit``; a set one cuts more.

    A real log's timing: a few steps of 1.7 median steps (jitter beside a late message) and
    two dropped samples. The per-joint fit fills the drop and differentiates across the late
    steps, as fit_log does offline; at gap_factor 1.5 each late step is a gap.
    """
    log = excitation_log(fourier_excitation(seed=3), load_dynamics(), seconds=10.0,
                         rate=1000.0)
    times = log.times.copy()
    times[[2000, 5000, 8000]] += 0.7e-3             # steps of 1.7 ms, then 0.3 ms
    keep = np.ones(len(log), bool)
    keep[[3000, 3001]] = False                      # a hole of 2 samples (3 ms)
    log = dataclasses.replace(log, times=times).rows(keep)
    write_bag(log, tmp_path / 'bag')
    offline = fit_log(read_log(tmp_path / 'bag'))
    node = start_sysid(ros)
    client = ros.node.create_client(FitDynamics, SYSID_FIT_SERVICE)
    response = ros.call(client, FitDynamics.Request(log_path=str(tmp_path / 'bag')))
    assert response.success and 'gap' not in response.message, response.message
    np.testing.assert_array_equal(table(response.estimates),
                                  [[fit.parameters[n].value for n in PARAMETER_NAMES[:4]]
                                   for fit in offline.joints])
    assert node.set_parameters([Parameter('gap_factor', value=1.5)])[0].successful
    cut = ros.call(client, FitDynamics.Request(log_path=str(tmp_path / 'bag')))
    assert cut.success and '3 gap(s) in the stream' in cut.message, cut.message


@pytest.mark.parametrize('name, value, words', [
    ('publish_period', -1.0, 'publish_period out of range'),      # the descriptor's range
    ('sample_timeout', math.nan, 'sample_timeout out of range'),
    ('sample_timeout', 0.0, 'sample_timeout must be finite and > 0'),   # the callback's check
    ('min_samples', 0, 'min_samples out of range'),
    ('experiment.step_time', 0.0, 'experiment.step_time must be finite and > 0'),
    ('experiment.speed_fraction', 1.5, 'experiment.speed_fraction out of range'),
    ('experiment.hold_offsets', [math.inf], 'experiment.hold_offsets must be'),
    ('window_samples', 10, 'read-only'),
    ('transmission_path', '/some/drives.yaml', 'read-only'),
    ('gap_factor', 0.5, 'gap_factor must be 0 (each fit its own) or finite and > 1'),
])
def test_parameters_are_validated_with_reasons(ros, name, value, words):
    node = start_sysid(ros)
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and words in result.reason, result.reason
    assert node.set_parameters([Parameter('publish_period', value=0.5)])[0].successful
    assert node.timer is not None and node.timer.timer_period_ns == 500_000_000


def aborted_with(answer, words: str) -> bool:
    """Return whether a goal ended aborted, success=false, its message naming ``words``."""
    result = answer.result
    return (answer.status == GoalStatus.STATUS_ABORTED and not result.success
            and words in result.message)


def test_run_experiments_aborts_what_it_cannot_do_with_the_reason(ros, tmp_path):
    node = start_sysid(ros, sample_timeout=0.5)
    client = ros.action_client(RunExperiments, SYSID_RUN_ACTION)
    tmp_path.joinpath('taken').mkdir()
    for goal, words in [
            (RunExperiments.Goal(joints=['shoulder', 'gripper']), 'unknown joint(s) gripper'),
            (RunExperiments.Goal(record_path=str(tmp_path / 'taken')), 'exists already'),
            (RunExperiments.Goal(), 'no joint_states for 0.5 s')]:   # no arm running
        answer = ros.call_action(client, goal)
        assert aborted_with(answer, words), (answer.status, answer.result.message)
    node.set_parameters([Parameter('experiment.hold_offsets', value=[0.0, 4.0])])
    start_mock(ros)
    answer = ros.call_action(client, RunExperiments.Goal(joints=['elbow']))
    assert aborted_with(answer, 'elbow [-0.675, 4.000] rad'), answer.result.message
    other = ros.add_node(SysIdNode, namespace='commanded', parameter_overrides=[
        Parameter('effort_from_command', value=True)])
    client = ros.action_client(RunExperiments, '/commanded/' + SYSID_RUN_ACTION)
    answer = ros.call_action(client, RunExperiments.Goal())
    assert aborted_with(answer, 'effort_from_command'), answer.result.message
    assert other.window is not None


def test_a_second_goal_is_rejected_and_a_cancelled_run_holds_and_answers_what_it_recorded(
        ros, tmp_path):
    """
    Cancelled in its velocity runs, the run tells the arm to hold; the partial bag is whole.

    A second goal sent while the run goes on is rejected; once it has ended, the next goal is
    taken (and aborted: it names no joint of the arm).
    """
    mock = start_mock(ros, real_time_factor=5.0)
    node = Child.node('sysid_node', '-p', 'use_sim_time:=true')
    bag = tmp_path / 'partial'
    try:
        client = ros.action_client(RunExperiments, SYSID_RUN_ACTION)
        await_the_installed_node(ros)
        feedback = []
        first = ros.send_goal(client, RunExperiments.Goal(record_path=str(bag)),
                              feedback.append, timeout=START_DEADLINE_S)
        assert first.accepted
        result = first.get_result_async()
        assert ros.spin_until(lambda: any(f.phase == 'velocity' for f in feedback),
                              RUN_DEADLINE_S)
        assert not ros.send_goal(client, RunExperiments.Goal()).accepted
        cancelling = first.cancel_goal_async()
        assert ros.spin_until(lambda: cancelling.done() and result.done(), RUN_DEADLINE_S)
        after = ros.call_action(client, RunExperiments.Goal(joints=['gripper']))
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 0 and 'Traceback' not in err, err
    assert len(cancelling.result().goals_canceling) == 1
    answer = result.result()
    message = answer.result.message
    assert answer.status == GoalStatus.STATUS_CANCELED and not answer.result.success
    assert message.startswith('experiments stopped: cancelled; '), message
    assert ros.spin_until(lambda: mock.sim.mode is ControlMode.POSITION)
    assert ros.spin_until(lambda: np.max(np.abs(mock.sim.qd)) < 1e-3)
    recorded = read_log(bag)
    assert f'{len(recorded)} samples over' in message and f'recorded to {bag}' in message
    assert len(recorded) >= feedback[-1].samples
    assert {'hold'} <= set(recorded.phase) <= {'', 'hold', 'velocity'}
    assert [j.joint_name for j in answer.result.least_squares.joints] == NAMES
    assert aborted_with(after, 'unknown joint(s) gripper'), after.result.message


def test_installed_node_publishes_the_fit_of_log_path_and_stops_cleanly(ros, tmp_path):
    truth = load_dynamics()
    write_bag(excitation_log(fourier_excitation(seed=4), truth, seconds=20.0, rate=1000.0),
              tmp_path / 'bag')
    estimates = ros.collect(DynamicsEstimates, SYSID_ESTIMATES_TOPIC, ESTIMATES_QOS)
    node = Child.node('sysid_node', '-p', f'log_path:={tmp_path / "bag"}')
    try:
        assert ros.spin_until(lambda: estimates, 3 * DEADLINE_S)
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 0 and 'Traceback' not in err, err
    e = errors(table(estimates[0]), truth)
    assert np.all(np.abs(e[:, :2]) < 1e-3) and np.all(np.abs(e[:, 2:]) < 1e-6), e


# Start-up configurations (-p arguments) the installed sysid_node refuses, and what it says.
BAD_STARTS = [
    ('log_path:=/no/such/log', 'log_path: /no/such/log: no such file or directory'),
    ("log_method:='fourier'", 'log_method must be one of ls, experiments'),
    ('window_samples:=0', 'window_samples out of range'),
    ('sample_timeout:=.nan', 'sample_timeout out of range'),
    ("model:='spline'", 'model must be one of per-joint, rigid-body'),
    ('urdf_path:=/no/such.urdf', 'urdf_path applies to model rigid-body only'),
    ('model:=rigid-body -p urdf_path:=/no/such.urdf', 'urdf_path: cannot read the URDF'),
    ('transmission_path:=/no/such.yaml', 'transmission_path applies to model rigid-body only'),
    ('model:=rigid-body -p transmission_path:=/no/such.yaml',
     'transmission_path: cannot read the transmission /no/such.yaml'),
    (f'model:=rigid-body -p transmission_path:={TX40 / "staubli_tx40_transmission.yaml"}',
     'transmission_path: the transmission names joint(s) joint_1, joint_2'),   # not this arm's
    (f'model:=rigid-body -p urdf_path:={TX40 / "tx40_mdh_modified.urdf"} -p '
     'log_path:=package://arm_kinematics/msg_examples/mock_log',
     'log_path: the rigid-body model needs every joint of the arm (joint_1'),
]


def test_installed_node_refuses_a_bad_start():
    """
    Each of BAD_STARTS: exit code 1, the reason on stderr, no traceback.

    The nodes start at once (one process start each took 1.5-2.3 s in turn).
    """
    nodes = [Child.node('sysid_node', *[a for part in setting.split(' -p ')
                                        for a in ('-p', part)])
             for setting, _ in BAD_STARTS]
    try:
        for node in nodes:
            node.process.wait(timeout=3 * DEADLINE_S)
    finally:
        codes = [node.stop() for node in nodes]
        errs = [node.stderr() for node in nodes]
    for code, err, (setting, words) in zip(codes, errs, BAD_STARTS):
        assert code == 1 and 'sysid_node: configuration error: ' in err and words in err, (
            setting, err)
        assert 'Traceback' not in err, (setting, err)


def test_ctrl_c_in_the_middle_of_a_run_leaves_the_arm_holding(ros):
    """
    The installed node is stopped during the velocity runs: the arm is told to hold.

    The node exits cleanly, its goal aborted first with the reason.
    """
    mock = start_mock(ros, real_time_factor=5.0)
    phases = ros.collect(String, SYSID_PHASE_TOPIC, COMMAND_QOS)
    node = Child.node('sysid_node', '-p', 'use_sim_time:=true')
    try:
        client = ros.action_client(RunExperiments, SYSID_RUN_ACTION)
        await_the_installed_node(ros)
        handle = ros.send_goal(client, RunExperiments.Goal(), timeout=START_DEADLINE_S)
        assert handle.accepted
        result = handle.get_result_async()
        assert ros.spin_until(lambda: any(p.data == 'velocity' for p in phases),
                              RUN_DEADLINE_S)
        node.process.send_signal(signal.SIGINT)
        assert ros.spin_until(lambda: node.process.poll() is not None)
    finally:
        code = node.stop()
        err = node.stderr()
    assert code == 0 and 'Traceback' not in err, err
    assert ros.spin_until(result.done)
    assert aborted_with(result.result(), 'experiments stopped: the node is shutting down')
    assert ros.spin_until(lambda: mock.sim.mode is ControlMode.POSITION)
    assert ros.spin_until(lambda: np.max(np.abs(mock.sim.qd)) < 1e-3)


def test_the_schedule_is_within_the_limits_and_labels_what_it_plans():
    settings = ex.ExperimentSettings()
    moving = [True, True, False, True, True]
    plan = ex.motion_plan(ARM, [0.0] * 5, moving, settings, start=10.0)
    assert plan.times[0] == 0.0 and np.all(np.diff(plan.times) > 0.0)
    assert [w.label for w in plan.phases] == ['hold'] * 3 + ['velocity'] * 2
    np.testing.assert_array_equal(plan.positions[:, 2], 0.0)        # elbow stays put
    np.testing.assert_array_equal(plan.positions[-1], 0.0)          # back at the centre
    np.testing.assert_array_equal(plan.velocities[-1], 0.0)
    holds = [ex.label_samples(np.array([w.begin, w.end - 1e-3]), plan.phases) for w in
             plan.phases]
    assert all(list(h) == [w.label] * 2 for h, w in zip(holds, plan.phases))
    with pytest.raises(ValueError, match='wrist_roll'):
        ex.motion_plan(ARM, [0.0, 0.0, 0.0, 0.0, 2.5], moving, settings, start=0.0)
    with pytest.raises(ValueError, match='beyond the effort limits'):
        ex.step_torques(ARM, [0.0, 9.5, 0.0, 0.0, 0.0], moving, settings, 1.0)
    with pytest.raises(ValueError, match='ramp_time must be finite and > 0'):
        ex.ExperimentSettings(ramp_time=-1.0)
    assert pathlib.Path(ex.__file__).read_text().count('import rclpy') == 0
