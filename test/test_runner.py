"""
The experiment runner against the simulation itself: no DDS, no threads, stream time only.

Each test steps an ArmSimulation at its 1 kHz physics, hands the runner a sample every 10
steps (the mock's 100 Hz joint states) and applies what the runner answers as the mock does:
trajectories timed in the stream's time, effort commands to the joints last claimed (the
mock's ``effort_joints``), position commands. The tolerances and the phases are
test_sysid_node's, where sysid_node runs the same runner over DDS.
"""

import concurrent.futures

from arm_kinematics.core.config import default_config
from arm_kinematics.core.monitor import COMMAND_TRANSIT_S, StreamPace
from arm_kinematics.dynamics.per_joint import PARAMETER_NAMES
from arm_kinematics.dynamics.simulation import ArmSimulation, Noise
from arm_kinematics.identification import experiments as ex
from arm_kinematics.identification.per_joint import fit_log, FitResult
from arm_kinematics.identification.runner import (
    ALL_JOINTS, EffortCommand, ExperimentRunner, PositionCommand,
    REST_LIMIT_S, Status, Step, STEP_RESPONSE_TIMEOUT_S, TrajectoryCommand)
from arm_kinematics.logs.joint_log import read_log
import numpy as np
import pytest
from test_sysid_node import (
    assert_the_derivations_shoulder, assert_within_tolerances, errors, NOISE, PHASES)

ARM = default_config()
NAMES = list(ARM.joint_names)
STEPS_PER_SAMPLE = 10         # 1 kHz physics, 100 Hz samples
STREAM_LIMIT_S = 150.0        # a run that has not ended by then never will
SETTINGS = ex.ExperimentSettings()
# sysid_node's defaults at its gap_factor 0: each fit's own gap, as fit_log's.
FIT_OPTIONS = {'experiments': {}, 'ls': {}}
HELD_RAD = 1e-6               # joints held while another is stepped stay this still [rad]
PACE_FACTOR = 10.0            # Mock's pace: a stream in sim time at x10


class Mock:
    """
    The simulated arm served as mock_hardware serves it, and what a run asked of it.

    ``take_efforts`` False: effort commands are dropped (no effort controller).
    ``trajectory_offset`` [rad] (J,): added to every trajectory's knots (an arm that misses).
    ``pace``: a StreamPace fed each sample as if it arrived at its stamp / PACE_FACTOR.
    """

    def __init__(self, model, noise=Noise(), take_efforts=True, trajectory_offset=None,
                 pace=None):
        self.sim = ArmSimulation(ARM, model=model, noise=noise)
        self.take_efforts, self.trajectory_offset = take_efforts, trajectory_offset
        self.effort_joints = None         # the claimed joints; None: all
        self.phases, self.claims, self.commands = [], [], []
        self.done = []                    # each sample's share of the schedule done
        self.pace = pace

    def apply(self, runner, step):
        """Apply a step's commands in order; answer each claim at once."""
        self.phases += step.phases
        for command in step.commands:
            self.commands.append((self.sim.time, command))
            if isinstance(command, TrajectoryCommand):
                plan = command.plan
                offset = 0.0 if self.trajectory_offset is None else self.trajectory_offset
                self.sim.command_trajectory(NAMES, plan.times, plan.positions + offset,
                                            plan.velocities, start_time=plan.start)
            elif isinstance(command, EffortCommand):
                if self.take_efforts:
                    self.sim.command_efforts(command.values, self.effort_joints)
            elif isinstance(command, PositionCommand):
                self.sim.command_positions(command.values)
            else:
                self.claims.append(command.joints)
                self.effort_joints = (None if command.joints == ALL_JOINTS
                                      else list(command.joints))
                self.apply(runner, runner.claimed())

    def sample(self, runner):
        """Step the physics to the next sample, hand it to the runner, apply its answer."""
        self.sim.step(STEPS_PER_SAMPLE)
        sample = self.sim.sample()
        if self.pace is not None:
            self.pace.arrived(sample.time, sample.time / PACE_FACTOR)
        step = runner.on_sample(sample.time, sample.position, sample.velocity, sample.effort)
        self.done.append(runner.progress.done)
        self.apply(runner, step)
        return step

    def run(self, runner, until=lambda: False):
        """Feed the runner until it ends (or ``until()``); it must within STREAM_LIMIT_S."""
        while not runner.finished and not until():
            assert self.sim.time < STREAM_LIMIT_S, (runner.waiting, self.phases)
            self.sample(runner)

    def sent(self, kind):
        """Return the (stream time, command) of each command of ``kind`` sent."""
        return [(t, c) for t, c in self.commands if isinstance(c, kind)]


def new_runner(joints=(), excitation=False, **options):
    return ExperimentRunner(ARM, options.pop('settings', SETTINGS), joints, excitation,
                            fit_options=FIT_OPTIONS, **options)


def table(fit: FitResult) -> np.ndarray:
    """(joints, 4) of I, B, gc, gs from a fit."""
    return np.array([[joint.parameters[name].value for name in PARAMETER_NAMES[:4]]
                     for joint in fit.joints])


def stderrs(fit: FitResult, truth) -> np.ndarray:
    """(joints, 4): the standard errors, relative for I and B as :func:`errors`."""
    stderr = np.array([[joint.parameters[name].stderr for name in PARAMETER_NAMES[:4]]
                       for joint in fit.joints])
    stderr[:, :2] /= truth.as_array()[:, :2]
    return stderr


@pytest.mark.parametrize('case', ['noiseless', 'noisy'])
def test_a_run_on_the_per_joint_plant_recovers_its_truth(tmp_path, case):
    """
    Every joint, with the excitation: the phases in order, both fits within tolerance.

    The excitation is designed at once (the default ``submit``). The progress grows to 1, the
    torque steps and their braking are left out of least squares, and the bag written is the
    recording: fitting it again gives the same experiments table.
    """
    noise = Noise(**{name[len('noise_'):]: value for name, value in NOISE.items()})
    mock = Mock('per_joint', noise=noise if case == 'noisy' else Noise())
    runner = new_runner(excitation=True)
    mock.run(runner)
    assert runner.status is Status.SUCCEEDED, runner.reason
    assert mock.phases == PHASES
    assert mock.done == sorted(mock.done) and mock.done[-1] == 1.0 and mock.done[0] < 0.01
    assert mock.claims == [tuple(NAMES), ALL_JOINTS] * 2
    assert isinstance(mock.commands[-1][1], PositionCommand)         # ends holding
    steps = [w for w in runner.windows if w.label == ex.PHASE_TORQUE_STEP]
    assert [(e.begin < w.begin, e.end) for e, w in zip(runner.excluded, steps)] == [
        (True, w.end + SETTINGS.return_time) for w in steps]
    bag = tmp_path / 'run'
    result = runner.result(str(bag))
    assert result.success, result.message
    assert f'recorded to {bag}' in result.message
    truth = mock.sim.dynamics
    assert_within_tolerances(errors(table(result.experiments), truth),
                             errors(table(result.least_squares), truth),
                             stderrs(result.experiments, truth), truth, case)
    recorded = read_log(bag)
    assert len(recorded) == runner.progress.samples == len(runner.times)
    np.testing.assert_array_equal(recorded.phase, runner.log().phase)
    again = fit_log(recorded, 'experiments', **FIT_OPTIONS['experiments'])
    np.testing.assert_allclose(table(again), table(result.experiments), rtol=1e-9, atol=1e-12)


def test_the_derivations_protocol_on_the_rigid_body_gives_the_derivations_shoulder():
    """
    The shoulder alone, claimed for the effort controller, the other joints held.

    On the physical arm that gives gc -0.882 N m, B 0.079994 N m s/rad and I = M_11 +
    armature 0.052051 kg m^2 (plus the method's own bias); each step's effort command drives
    the shoulder only, and the held joints do not move while it runs.
    """
    mock = Mock('rigid_body')
    runner = new_runner(['shoulder'])
    mock.run(runner)
    assert runner.status is Status.SUCCEEDED, runner.reason
    assert mock.phases == PHASES[:-2]                                # no excitation
    assert mock.claims == [('shoulder',), ALL_JOINTS] * 2
    assert [len(c.values) for _, c in mock.sent(EffortCommand)] == [1, 1]
    log = runner.log()
    stepping = log.phase == ex.PHASE_TORQUE_STEP
    others = [j for j, name in enumerate(NAMES) if name != 'shoulder']
    assert np.max(np.abs(log.position[stepping][:, others])) < HELD_RAD
    result = runner.result()
    assert result.success, result.message
    (shoulder,) = result.experiments.joints
    assert_the_derivations_shoulder(
        {name: shoulder.parameters[name].value for name in PARAMETER_NAMES[:3]},
        mock.sim.plant.per_joint_equivalent())


def test_without_claims_every_joint_gets_an_effort_command_the_others_their_holding_torque():
    mock = Mock('per_joint')
    runner = new_runner(['elbow'], claims=False)
    mock.run(runner)
    assert runner.status is Status.SUCCEEDED, runner.reason
    assert mock.claims == []
    elbow = NAMES.index('elbow')
    holding = mock.sim.gravity(np.zeros(len(NAMES)))
    for (_, command), direction in zip(mock.sent(EffortCommand), (1.0, -1.0)):
        expected = holding.copy()
        expected[elbow] += direction * SETTINGS.step_torque_fraction * ARM.effort[elbow]
        np.testing.assert_allclose(command.values, expected, atol=1e-9)
    result = runner.result()
    assert result.success, result.message
    assert [j.joint for j in result.experiments.joints] == ['elbow']


def test_an_excitation_designed_elsewhere_is_waited_for_at_rest():
    """``submit`` returns a future that is done later: the arm rests until it is, then plays."""
    designs = []

    def submit(work, *args):
        designs.append((concurrent.futures.Future(), work, args))
        return designs[-1][0]

    mock = Mock('per_joint')
    runner = new_runner(['wrist_pitch'], excitation=True, submit=submit)
    mock.run(runner, until=lambda: runner.waiting == 'designing the excitation')
    (future, work, args), = designs
    before = len(mock.commands)
    for _ in range(50):                                     # half a second of stream
        assert mock.sample(runner) == Step()
    assert runner.waiting == 'designing the excitation' and len(mock.commands) == before
    future.set_result(work(*args))
    mock.run(runner)
    assert runner.status is Status.SUCCEEDED, runner.reason
    assert mock.phases == PHASES
    (start, command), = [(t, c) for t, c in mock.sent(TrajectoryCommand)[1:]]
    assert command.plan.start == pytest.approx(start)      # from the sample it was sent at
    assert runner.result().success


def test_at_the_streams_pace_each_trajectory_leaves_its_transit_room():
    """
    Sim time at x10: a trajectory starts 10 COMMAND_TRANSIT_S of stream time after its sample.

    So its trip to the controller (wall time) ends before its first point is due.
    """
    mock = Mock('per_joint', pace=StreamPace())
    runner = new_runner(['wrist_pitch'], excitation=True, pace=mock.pace)
    mock.run(runner)
    assert runner.status is Status.SUCCEEDED, runner.reason
    assert mock.phases == PHASES
    sent = mock.sent(TrajectoryCommand)
    assert len(sent) == 2
    for at, command in sent:
        assert command.plan.start == pytest.approx(at + PACE_FACTOR * COMMAND_TRANSIT_S)


def test_an_arm_that_never_takes_an_effort_command_fails_in_stream_time():
    mock = Mock('per_joint', take_efforts=False)
    runner = new_runner(['shoulder'])
    mock.run(runner)
    assert runner.status is Status.FAILED
    assert runner.reason == ('the arm did not take the effort command on '
                             'forward_effort_controller/commands within 5.0 s (is an effort '
                             'controller active?)')
    (sent, _), = mock.sent(EffortCommand)
    assert sent + STEP_RESPONSE_TIMEOUT_S < runner.latest <= sent + STEP_RESPONSE_TIMEOUT_S + 0.01
    last, hold = mock.commands[-1]
    assert last == runner.latest and isinstance(hold, PositionCommand)
    np.testing.assert_array_equal(hold.values, runner.positions[-1])     # where it is
    assert mock.phases[-1] == ex.PHASE_NONE
    result = runner.result()
    assert not result.success and result.experiments is None and result.least_squares is None
    assert result.message == f'experiments stopped: {runner.reason}'


def test_an_arm_that_does_not_come_to_rest_at_its_centre_fails_in_stream_time():
    offset = np.zeros(len(NAMES))
    offset[NAMES.index('shoulder')] = 0.01                   # it stops 10 mrad off
    mock = Mock('per_joint', trajectory_offset=offset)
    runner = new_runner(['shoulder'])
    mock.run(runner)
    assert runner.status is Status.FAILED
    limit = SETTINGS.settle_time + REST_LIMIT_S
    assert runner.reason == (f'the arm did not come to rest at its centre within {limit:g} s '
                             '(settling before a torque step)')
    (_, motion), = mock.sent(TrajectoryCommand)
    assert motion.plan.end + limit < runner.latest <= motion.plan.end + limit + 0.02
    assert mock.sent(EffortCommand) == []
    assert isinstance(mock.commands[-1][1], PositionCommand)


def test_a_stopped_run_holds_and_answers_what_it_recorded(tmp_path):
    """Stopped in its velocity runs: a hold where the arm is, then the fits of what came."""
    mock = Mock('per_joint')
    runner = new_runner()
    mock.run(runner, until=lambda: ex.PHASE_VELOCITY in mock.phases)
    samples = len(runner.times)
    step = runner.stop('cancelled')
    (hold,) = step.commands
    assert isinstance(hold, PositionCommand) and step.phases == (ex.PHASE_NONE,)
    np.testing.assert_array_equal(hold.values, runner.positions[-1])
    assert runner.status is Status.STOPPED and runner.stop('again') == Step()
    mock.apply(runner, step)
    for _ in range(100):
        assert mock.sample(runner) == Step()                   # nothing more recorded
    assert len(runner.times) == samples
    assert np.max(np.abs(mock.sim.qd)) < 1e-3                  # the arm holds
    bag = tmp_path / 'partial'
    result = runner.result(str(bag))
    assert not result.success
    assert result.message.startswith('experiments stopped: cancelled; '), result.message
    assert f'{samples} samples over' in result.message and f'recorded to {bag}' in result.message
    assert [j.joint for j in result.least_squares.joints] == NAMES
    recorded = read_log(bag)
    assert len(recorded) == samples
    assert {'hold'} <= set(recorded.phase) <= {'', 'hold', 'velocity'}


def test_what_the_runner_refuses():
    with pytest.raises(ValueError, match=r'unknown joint\(s\) gripper \(the arm has base_yaw'):
        new_runner(['shoulder', 'gripper'])
    runner = new_runner()
    with pytest.raises(RuntimeError, match='the run goes on'):
        runner.result()
    assert runner.stop('cancelled') == Step()                  # no sample: nothing to hold
    assert runner.result().message.startswith('experiments stopped: cancelled; ')
    runner = new_runner()
    runner.on_sample(1.0, np.zeros(5), None, np.zeros(5))
    with pytest.raises(ValueError, match='not after the last'):
        runner.on_sample(1.0, np.zeros(5), None, np.zeros(5))
    far = ex.ExperimentSettings(hold_offsets=(0.0, 4.0))
    runner = new_runner(['elbow'], settings=far)
    step = runner.on_sample(1.0, np.zeros(5), None, np.zeros(5))
    assert runner.status is Status.FAILED and 'elbow [-0.675, 4.000] rad' in runner.reason
    assert [type(c) for c in step.commands] == [PositionCommand]
    assert runner.claimed() == Step() and runner.fail('later') == Step()
