"""
sysid_node: each joint's I, B and G from the live joint states, a recorded log, or experiments.

Subscribes ``joint_states`` (sensor_msgs/JointState, JOINT_STATE_QOS, overridable; joints by
name; the header stamp is the sample time, or the receive time when it is zero) and keeps the
latest ``window_samples`` in a sliding window. The torque is JointState.effort, or with
``effort_from_command`` the latest command on ``forward_effort_controller/commands``
(std_msgs/Float64MultiArray, joint order; samples before the first one are dropped).

Publishes ``sysid/estimates`` (arm_kinematics_interfaces/DynamicsEstimates; reliable,
transient local, depth 1, so a late subscriber gets the latest): every ``publish_period`` s of
wall time, once the window holds ``min_samples``, a least-squares fit of the window, done in a
worker thread (one at a time, a period skipped while one runs); a fit that fails (LogError,
ValueError) is logged, throttled, and nothing is published. With ``log_path`` the node fits
that log at start and publishes the result first; a log it cannot fit stops it (exit 1).

With ``model`` rigid-body (read-only; ``urdf_path`` for a URDF's kinematics) the live fit is
the whole arm's instead: every new sample goes into the rigid-body normal equations
(:class:`~arm_kinematics.identification.rigid_body.LiveRigidBodyFit`, memory bounded), solved
every ``publish_period`` s in the worker and published on ``sysid/rigid_body_estimates``
(arm_kinematics_interfaces/RigidBodyEstimates, latched as the estimates). After each fit
``sysid/torque`` (TorqueComparison) carries the measured beside the predicted torque, at most
TORQUE_POINTS samples, for plots.

A service and an action (their callbacks hand the work to worker threads and await it, so a
long call never stops the single-threaded executor from taking in the joint states):

* ``sysid/fit`` (service FitDynamics): fit the window or ``log_path`` now, by ``model``
  per-joint (``method`` 'ls' when empty) or rigid-body (answered in ``rigid_body``); ``topic``
  in a bag; success=false with the reason for a bad log or option.
* ``sysid/run_experiments`` (action RunExperiments): drive the arm through the derivation's
  experiments (:mod:`arm_kinematics.identification.experiments`) from where it stands, over
  ``joint_trajectory_controller/joint_trajectory``, ``forward_effort_controller/commands`` and
  ``forward_position_controller/commands``, announcing each phase on ``sysid/phase``
  (std_msgs/String, '' between phases), optionally a Fourier excitation; it records the joint
  states, fits by 'experiments' and by 'ls' and answers both tables (and writes the whole
  recording as a rosbag2 mcap at ``record_path``). Least squares leaves out each torque step
  and its braking (from the effort command to the end of ``experiment.return_time``): the
  arm takes a command when it arrives, between two joint states, and a torque jump that the
  samples cannot place in time biases I by about 10 % at 100 Hz. Waits are on the stream's own
  stamps, so it works in real and simulated time alike, and the arm rests while the
  excitation is designed (from a fit of the holds and velocity runs, in a worker during the
  steps). One goal at a time: a second one while a run goes on is rejected. Feedback: the
  phase at each change and every FEEDBACK_PERIOD_S wall seconds, with the share of the
  planned schedule done (in stream time). Cancelled, or stopped by the node's shutdown (the
  goal is then aborted), the arm is told to hold where it is and the result (success=false,
  the message saying why) has the fits of what was recorded so far, written to record_path
  as a whole bag. Aborted with the reason (success=false): unknown joints,
  ``effort_from_command`` (the holds and runs are under position control, whose torque only
  JointState.effort carries), an existing record_path, a plan outside the limits, no joint
  states for ``sample_timeout`` s (then too the arm is told to hold where it is). The window
  is not fitted on the timer during a run.

Every fit treats a step between joint states longer than ``gap_factor`` median steps as a gap
(a dropped message makes two steps): nothing is differentiated across it. Parameters are
declared with descriptors (``PARAMETERS``); run-time changes are validated and refused with a
reason. :func:`comparison_rows` puts a run's two tables beside the truth and the derivation's
figures (for the demo).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import pathlib
import sys
import threading
from typing import Any, Callable, Optional, Sequence

from arm_kinematics.core.config import ConfigError
from arm_kinematics.core.joint_state import JointStateError, NonFiniteJointError, select_positions
from arm_kinematics.core.names import (
    EFFORT_COMMAND_TOPIC, JOINT_STATES_TOPIC, NS_PER_S, POSITION_COMMAND_TOPIC,
    SYSID_ESTIMATES_TOPIC, SYSID_FIT_SERVICE, SYSID_PHASE_TOPIC, SYSID_RIGID_BODY_TOPIC,
    SYSID_RUN_ACTION, SYSID_TORQUE_TOPIC, TRAJECTORY_TOPIC)
from arm_kinematics.dynamics.per_joint import load_dynamics
from arm_kinematics.identification import experiments as ex, rigid_body as rb
from arm_kinematics.identification.model_file import MODELS
from arm_kinematics.identification.per_joint import (
    DEFAULT_WINDOW_SAMPLES, fit_log, FitResult, INITIAL_WINDOW, METHODS, SampleWindow,
    torque_prediction)
from arm_kinematics.logs.joint_log import (
    DEFAULT_EFFORT_TOPIC, DEFAULT_TOPIC, JointLog, LogError, read_log, write_bag)
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, overridable,
    resolve_path, run_node, SERVICE_CLIENT_QOS, steady_clock, WARN_THROTTLE_S)
from arm_kinematics.ros.messages import time_message, trajectory_message
from arm_kinematics_interfaces.action import RunExperiments
from arm_kinematics_interfaces.msg import (
    DynamicsEstimates, JointEstimate, RigidBodyEstimates, TorqueComparison)
from arm_kinematics_interfaces.srv import FitDynamics
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

# Latched: the latest estimates reach subscribers that join later.
ESTIMATES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
# The torque plot's latest stretch: reliable, the latest only.
TORQUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE)
TORQUE_POINTS = 500           # sysid/torque: at most this many samples (decimated)
TORQUE_SECONDS = 10.0         # ... of the latest stretch of the window [s]
SERVICE_WORKERS = 2           # a fit and a run of the experiments at once
STEP_RESPONSE_TIMEOUT_S = 1.0  # stream time for the arm to show an effort command [s]
REST_RAD = 2e-3               # at rest: within this of the centre for half a settle_time [rad]
REST_LIMIT_S = 10.0           # stream time allowed past settle_time to come to rest [s]
STOP_TIMEOUT_S = 5.0          # destroy_node waits this long for a run to put the arm on hold
FEEDBACK_PERIOD_S = 0.5       # wall seconds between a run's progress feedbacks

EXPERIMENT_DEFAULTS = ex.ExperimentSettings()
# name: (default, description, read_only)
PARAMETERS = {
    'window_samples': (DEFAULT_WINDOW_SAMPLES, 'live samples kept in the sliding window', True),
    'model': ('per-joint', "the live fit and log_path's: 'per-joint' (each joint alone, on "
              "sysid/estimates) or 'rigid-body' (the whole arm's base parameters, summed as the "
              'samples come, on sysid/rigid_body_estimates)', True),
    'urdf_path': ('', "rigid-body: this URDF's kinematics instead of the arm parameters' (an "
                  'absolute path or package://<package>/<path>)', True),
    'min_samples': (1000, 'fewest samples in the window before it is fitted and published',
                    False),
    'publish_period': (1.0, 'wall seconds between fits of the window published on '
                       'sysid/estimates; 0: off', False),
    'effort_from_command': (False, 'take the torque from forward_effort_controller/commands '
                            'instead of JointState.effort (live and logs)', True),
    'gap_factor': (1.5, 'a step between joint states over this many median steps is a gap, not '
                   'differentiated across (a dropped message makes 2)', False),
    'coulomb': (False, 'also fit Coulomb friction (least squares)', False),
    'robust': (False, 'Huber weighting against outliers (least squares)', False),
    'log_path': ('', 'rosbag2 (mcap, sqlite3) or CSV log to fit at start and publish: an '
                 'absolute path or package://<package>/<path>', True),
    'log_method': ('ls', "method for log_path: 'ls' or 'experiments'", True),
    'log_topic': (DEFAULT_TOPIC, 'joint-state topic of log_path in a bag', True),
    'sample_timeout': (5.0, 'run_experiments gives up after this many wall seconds without a '
                       'joint state [s]', False),
    'experiment.hold_offsets': (list(EXPERIMENT_DEFAULTS.hold_offsets),
                                'hold poses relative to the start pose [rad]', False),
    'experiment.hold_time': (EXPERIMENT_DEFAULTS.hold_time, 'still at each hold pose, after '
                             'settling [s]', False),
    'experiment.settle_time': (EXPERIMENT_DEFAULTS.settle_time, 'settling after each move '
                               '[s]', False),
    'experiment.speed_fraction': (EXPERIMENT_DEFAULTS.speed_fraction, 'velocity runs and '
                                  'moves at this share of each speed limit, (0, 1]', False),
    'experiment.ramp_time': (EXPERIMENT_DEFAULTS.ramp_time, 'velocity runs: ramp to speed '
                             '[s]', False),
    'experiment.cruise_time': (EXPERIMENT_DEFAULTS.cruise_time, 'velocity runs: at constant '
                               'speed [s]', False),
    'experiment.step_torque_fraction': (EXPERIMENT_DEFAULTS.step_torque_fraction, 'torque '
                                        'steps: T_I as a share of each effort limit, (0, 1]',
                                        False),
    'experiment.step_time': (EXPERIMENT_DEFAULTS.step_time, 'torque steps: duration [s]',
                             False),
    'experiment.return_time': (EXPERIMENT_DEFAULTS.return_time, 'after a torque step: braking '
                               'and return to the start pose [s]', False),
    'experiment.excitation_seconds': (EXPERIMENT_DEFAULTS.excitation_seconds, 'Fourier '
                                      'excitation, rounded up to whole periods [s]', False),
    'experiment.excitation_seed': (EXPERIMENT_DEFAULTS.excitation_seed, 'seed of the '
                                   'excitation design', False),
    'experiment.lead_time': (EXPERIMENT_DEFAULTS.lead_time, 'trajectories start this long '
                             'after the latest joint state [s]', False),
    'experiment.initial_window': (INITIAL_WINDOW, 'torque step: I from a quadratic over this '
                                  'long after the step [s]', False),
    'experiment.effort_joints_node': ('mock_hardware', "torque steps: set this node's "
                                      'effort_joints to the stepped joints, so that the others '
                                      "stay held (the mock's effort controller); empty: every "
                                      'joint gets an effort command, the others their holding '
                                      'torque (on a coupled arm they then move)', True),
}

# Finite ranges of the scalar parameters (in the descriptors: rclpy enforces them, and
# `ros2 param describe` shows them); check_parameters adds what a range cannot say (> 0).
HOUR_S = 3600.0
LIMITS = {
    'window_samples': (1, 100_000_000), 'min_samples': (1, 100_000_000),
    'publish_period': (0.0, HOUR_S), 'gap_factor': (1.0, 1000.0),
    'sample_timeout': (0.0, HOUR_S), 'experiment.hold_time': (0.0, HOUR_S),
    'experiment.settle_time': (0.0, HOUR_S), 'experiment.speed_fraction': (0.0, 1.0),
    'experiment.ramp_time': (0.0, HOUR_S), 'experiment.cruise_time': (0.0, HOUR_S),
    'experiment.step_torque_fraction': (0.0, 1.0), 'experiment.step_time': (0.0, HOUR_S),
    'experiment.return_time': (0.0, HOUR_S), 'experiment.excitation_seconds': (0.0, HOUR_S),
    'experiment.excitation_seed': (0, 2 ** 31 - 1), 'experiment.lead_time': (0.0, HOUR_S),
    'experiment.initial_window': (0.0, 1.0),
}


class RunAborted(Exception):
    """The experiments cannot go on; the message says why."""


class RunStopped(RunAborted):
    """The run was cancelled or the node stops: what was recorded so far is still answered."""


@dataclasses.dataclass
class Progress:
    """A run's phase and how far it is through its planned schedule, in stream time [s]."""

    phase: str = ex.PHASE_NONE
    start: float = math.nan       # the stamp the schedule starts at
    planned: float = math.nan     # its planned length: estimated, then exact once known
    done: float = 0.0             # the share of it done, 0..1 (it never goes back)
    elapsed: float = 0.0          # since start
    samples: int = 0              # recorded

    def update(self, recorder: Optional[Recorder]) -> None:
        """Take a recording's latest stamp and size (the last ones stay once it is over)."""
        if recorder is None or not len(recorder) or math.isnan(self.start):
            return
        self.samples, self.elapsed = len(recorder), recorder.latest_time - self.start
        if self.planned > 0.0:
            self.done = max(self.done, min(1.0, self.elapsed / self.planned))

    def feedback(self) -> RunExperiments.Feedback:
        """Return the action's feedback message."""
        return RunExperiments.Feedback(phase=self.phase, progress=self.done,
                                       elapsed=self.elapsed, samples=self.samples)


def planned_seconds(motion: ex.TrajectoryPlan, settings: ex.ExperimentSettings,
                    excitation: bool) -> float:
    """
    Return the planned length [s] of a run whose holds and velocity runs are ``motion``.

    Each torque step: settle_time at rest, the step, braking and return; the excitation:
    its lead, excitation_seconds (before they are rounded up to whole periods), settling.
    """
    steps = 2.0 * (settings.settle_time + settings.step_time + settings.return_time)
    tail = (settings.lead_time + settings.excitation_seconds + settings.settle_time
            if excitation else 0.0)
    return motion.end - motion.start + steps + tail


class Recorder:
    """The samples received during a run, in arrival order (strictly increasing stamps)."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.velocities: list[Optional[np.ndarray]] = []
        self.efforts: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.times)

    def append(self, time: float, position: np.ndarray, velocity: Optional[np.ndarray],
               effort: np.ndarray) -> None:
        """Add one sample (the caller checked that it is newer than the last)."""
        self.times.append(time)
        self.positions.append(position)
        self.velocities.append(velocity)
        self.efforts.append(effort)

    @property
    def latest_time(self) -> float:
        """Return the stamp of the latest sample [s] (-inf when none)."""
        return self.times[-1] if self.times else -math.inf

    def mean_effort(self, since: float) -> np.ndarray:
        """Return the mean effort [N m] (J,) of the samples stamped at or after ``since``."""
        start = int(np.searchsorted(self.times, since))
        return np.mean(self.efforts[min(start, len(self.times) - 1):], axis=0)

    def log(self, joint_names: Sequence[str], windows: Sequence[ex.PhaseWindow]) -> JointLog:
        """Return the recording as a JointLog labelled by ``windows`` (LogError if unusable)."""
        velocity = (np.array(self.velocities) if self.velocities
                    and all(v is not None for v in self.velocities) else None)
        return JointLog(np.array(self.times), tuple(joint_names), np.array(self.positions),
                        velocity, np.array(self.efforts), ex.label_samples(self.times, windows))


class SysIdNode(Node):
    """Joint states in; dynamics estimates out, on a timer and on request; experiments."""

    NODE_NAME = 'sysid_node'

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.names = list(self.arm.joint_names)
        p = {name: declare_parameter(self, name, default, text, read_only, LIMITS.get(name))
             for name, (default, text, read_only) in PARAMETERS.items()}
        self.values = dict(p)
        self.check_startup(p)
        self.condition = threading.Condition()
        self.window = SampleWindow(self.names, p['window_samples'])
        self.recorder: Optional[Recorder] = None
        self.commanded: Optional[np.ndarray] = None
        self.stopping = threading.Event()
        self.cancelled = threading.Event()
        self.run_lock = threading.Lock()        # taken by an accepted goal, until its run ends
        self.goal: Optional[ServerGoalHandle] = None
        self.progress = Progress()
        self.fitter = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix='sysid_fit')
        self.workers = concurrent.futures.ThreadPoolExecutor(
            max_workers=SERVICE_WORKERS, thread_name_prefix='sysid_service')
        self.pending: Optional[concurrent.futures.Future] = None
        self.timer = None
        self.kinematics = self.live = None
        self.live_batch: list[tuple] = []
        if p['model'] == 'rigid-body':
            self.kinematics = (rb.urdf_model(resolve_path(p['urdf_path'])) if p['urdf_path']
                               else rb.arm_model(self.arm))
            self.live = rb.LiveRigidBodyFit(self.kinematics, gap_factor=p['gap_factor'])
        self.estimates_publisher = self.create_publisher(DynamicsEstimates, SYSID_ESTIMATES_TOPIC,
                                                         ESTIMATES_QOS)
        self.rigid_publisher = self.create_publisher(RigidBodyEstimates, SYSID_RIGID_BODY_TOPIC,
                                                     ESTIMATES_QOS)
        self.torque_publisher = self.create_publisher(TorqueComparison, SYSID_TORQUE_TOPIC,
                                                      TORQUE_QOS)
        self.phase_publisher = self.create_publisher(String, SYSID_PHASE_TOPIC, COMMAND_QOS)
        self.trajectory_publisher = self.create_publisher(JointTrajectory, TRAJECTORY_TOPIC,
                                                          COMMAND_QOS)
        self.effort_publisher = self.create_publisher(Float64MultiArray, EFFORT_COMMAND_TOPIC,
                                                      COMMAND_QOS)
        self.position_publisher = self.create_publisher(Float64MultiArray,
                                                        POSITION_COMMAND_TOPIC, COMMAND_QOS)
        claimer = p['experiment.effort_joints_node']
        self.effort_joints_client = (self.create_client(
            SetParameters, f'{claimer}/set_parameters', qos_profile=SERVICE_CLIENT_QOS)
            if claimer else None)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self.on_joint_state,
                                 **overridable(JOINT_STATE_QOS))
        if p['effort_from_command']:
            self.create_subscription(Float64MultiArray, EFFORT_COMMAND_TOPIC,
                                     self.on_effort_command, COMMAND_QOS)
        # An awaiting callback holds its callback group: the service and action get their own.
        services = ReentrantCallbackGroup()
        self.create_service(FitDynamics, SYSID_FIT_SERVICE, self.on_fit, callback_group=services)
        self.action_server = ActionServer(
            self, RunExperiments, SYSID_RUN_ACTION, self.on_execute, callback_group=services,
            goal_callback=self.on_goal, cancel_callback=self.on_cancel)
        self.create_timer(FEEDBACK_PERIOD_S, self.send_feedback, clock=steady_clock())
        self.add_on_set_parameters_callback(self.check_parameters)
        self.add_post_set_parameters_callback(self.apply_parameters)
        if p['log_path']:
            self.publish_log_fit(p)
        self.reset_timer()
        self.get_logger().info(
            f'window of {p["window_samples"]} samples, torque from '
            + ('forward_effort_controller/commands' if p['effort_from_command']
               else 'JointState.effort')
            + (f', fit every {p["publish_period"]:g} s' if p['publish_period'] > 0 else ''))

    # --- parameters ----------------------------------------------------------------------------

    def check_startup(self, p: dict[str, Any]) -> None:
        """Refuse a bad start-up configuration (ConfigError naming the parameter)."""
        if p['window_samples'] < 1:
            raise ConfigError(f'window_samples must be >= 1, got {p["window_samples"]}')
        if p['log_method'] not in METHODS:
            raise ConfigError(f'log_method must be one of {", ".join(METHODS)}, got '
                              f'{p["log_method"]!r}')
        if p['model'] not in MODELS:
            raise ConfigError(f'model must be one of {", ".join(MODELS)}, got {p["model"]!r}')
        if p['urdf_path'] and p['model'] != 'rigid-body':
            raise ConfigError('urdf_path applies to model rigid-body only')
        if p['urdf_path']:
            try:
                model = rb.urdf_model(resolve_path(p['urdf_path']))
            except ValueError as error:
                raise ConfigError(f'urdf_path: {error}') from None
            missing = [n for n in model.names[1:] if n not in self.names]
            if missing:
                raise ConfigError(f'urdf_path: its joints {", ".join(missing)} are not the '
                                  f'arm\'s ({", ".join(self.names)})')
        result = self.check_parameters([Parameter(name, value=p[name]) for name in p])
        if not result.successful:
            raise ConfigError(result.reason)

    def check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse non-finite or negative periods, bad counts and bad experiment settings."""
        values = dict(self.values)
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            values[name] = value
            if name == 'publish_period' and not (math.isfinite(value) and value >= 0.0):
                return _refuse(f'{name} must be finite and >= 0 s (0: off)')
            if name == 'sample_timeout' and not (math.isfinite(value) and value > 0.0):
                return _refuse(f'{name} must be finite and > 0 s')
            if name == 'gap_factor' and not (math.isfinite(value) and value > 1.0):
                return _refuse(f'{name} must be finite and > 1')
            if name == 'min_samples' and value < 1:
                return _refuse(f'{name} must be >= 1')
            if name == 'experiment.initial_window' and not (math.isfinite(value)
                                                            and value > 0.0):
                return _refuse(f'{name} must be finite and > 0 s')
        try:
            experiment_settings(values)
        except ValueError as error:
            return _refuse(f'experiment.{error}')
        return SetParametersResult(successful=True)

    def apply_parameters(self, parameters: list[Parameter]) -> None:
        """Take the new values; restart the publishing timer when its period changed."""
        for parameter in parameters:
            self.values[parameter.name] = parameter.value
            if parameter.name == 'publish_period':
                self.reset_timer()

    def reset_timer(self) -> None:
        """(Re)create the timer of the window fits, every publish_period s (0: none)."""
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        period = self.values['publish_period']
        if period > 0.0:
            self.timer = self.create_timer(period, self.on_timer, clock=steady_clock())

    # --- input ---------------------------------------------------------------------------------

    def on_effort_command(self, message: Float64MultiArray) -> None:
        """Keep the latest commanded torque [N m] (joint order), the torque of what follows."""
        values = np.asarray(message.data, dtype=float)
        if values.shape != (len(self.names),) or not np.all(np.isfinite(values)):
            self.get_logger().warning(
                f'{EFFORT_COMMAND_TOPIC}: {len(values)} values (expected {len(self.names)}) '
                'or not finite; ignored', throttle_duration_sec=WARN_THROTTLE_S)
            return
        self.commanded = values

    def on_joint_state(self, message: JointState) -> None:
        """Add one sample to the window (and to a run's recording), or warn why not."""
        try:
            q = select_positions(message.name, message.position, self.names)
            qd = None
            if len(message.velocity):
                try:
                    qd = select_positions(message.name, message.velocity, self.names,
                                          'velocity')
                except NonFiniteJointError:
                    pass                # NaN velocities: differentiated from the positions
            if self.values['effort_from_command']:
                if self.commanded is None:
                    return              # no torque known yet
                tau = self.commanded
            elif len(message.effort):
                tau = select_positions(message.name, message.effort, self.names, 'effort')
            else:
                raise JointStateError('no effort (the torque): record it, or set '
                                      'effort_from_command')
        except JointStateError as error:
            self.get_logger().warning(f'joint_states: {error}; sample ignored',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        stamp = message.header.stamp
        time = stamp.sec + stamp.nanosec / NS_PER_S
        if time == 0.0:
            time = self.get_clock().now().nanoseconds / NS_PER_S
        with self.condition:
            if not self.window.append(time, q, tau, qd):
                self.get_logger().warning(
                    f'joint_states: stamp {time:.9f} s is not after the last one; sample '
                    'ignored', throttle_duration_sec=WARN_THROTTLE_S)
                return
            if self.recorder is not None:
                self.recorder.append(time, q, qd, tau)
            if self.live is not None:
                self.live_batch.append((time, q, tau, qd))
            self.condition.notify_all()

    # --- estimates -----------------------------------------------------------------------------

    def fit_options(self, method: str, **least_squares: Any) -> dict[str, Any]:
        """Return fit_log's options for ``method`` from the parameters (LS ones overridable)."""
        if method == 'experiments':     # LS options asked for are passed on, to be refused
            return {'gap_factor': self.values['gap_factor'],
                    'initial_window': self.values['experiment.initial_window'],
                    **{name: value for name, value in least_squares.items() if value}}
        options = {'coulomb': self.values['coulomb'], 'robust': self.values['robust']}
        options.update(least_squares)
        return {'gap_factor': self.values['gap_factor'], **options}

    def on_timer(self) -> None:
        """Hand a copy of the window to the worker, unless a fit or a run goes on, or too few."""
        if self.pending is not None and not self.pending.done() or self.run_lock.locked():
            return
        with self.condition:
            if len(self.window) < self.values['min_samples']:
                return
            try:
                log = self.window.log()
            except LogError as error:
                self.warn_fit(error)
                return
            batch, self.live_batch = self.live_batch, []
        if self.live is not None:
            self.pending = self.fitter.submit(self.fit_live_rigid_body, batch, log)
        else:
            self.pending = self.fitter.submit(self.fit_and_publish, log, self.fit_options('ls'))

    def fit_and_publish(self, log: JointLog, options: dict[str, Any]) -> None:
        """Fit the window's copy by least squares and publish it (worker thread)."""
        try:
            result = fit_log(log, 'ls', **options)
            times, measured, predicted = torque_prediction(result, log)
        except (LogError, ValueError) as error:
            self.warn_fit(error)
            return
        if not self.stopping.is_set():
            self.estimates_publisher.publish(estimates_message(result, log.times[-1]))
            self.publish_torque('per-joint', result.joints, times, measured, predicted)

    def fit_live_rigid_body(self, batch: list[tuple], log: JointLog) -> None:
        """Add the samples since the last fit to the rigid-body sums and publish (worker)."""
        if batch:
            times = np.array([b[0] for b in batch])
            velocity = None if any(b[3] is None for b in batch) else np.array(
                [b[3] for b in batch])
            self.live.add(times, np.array([b[1] for b in batch]), np.array([b[2] for b in batch]),
                          velocity)
        result = self.live.result()
        if result is None or self.stopping.is_set():
            return
        recent = log.rows(log.times >= log.times[-1] - TORQUE_SECONDS)
        predicted = rb.predict_log(result, recent, self.kinematics)
        self.rigid_publisher.publish(rigid_body_message(result, log.times[-1]))
        self.publish_torque('rigid-body', result.joint_names, recent.times,
                            recent.select(result.joint_names).effort, predicted)

    def publish_torque(self, model: str, joints: Sequence, times: np.ndarray,
                       measured: np.ndarray, predicted: np.ndarray) -> None:
        """Publish measured beside predicted torque, decimated to TORQUE_POINTS samples."""
        names = [getattr(j, 'joint', j) for j in joints]
        stride = max(1, -(-len(times) // TORQUE_POINTS))
        message = TorqueComparison(model=model, joint_names=names,
                                   times=times[::stride].tolist(),
                                   measured=measured[::stride].ravel().tolist(),
                                   predicted=predicted[::stride].ravel().tolist())
        message.header.stamp = time_message(float(times[-1]) if len(times) else 0.0)
        self.torque_publisher.publish(message)

    def warn_fit(self, error: Exception) -> None:
        """Log a failed fit of the window, throttled."""
        self.get_logger().warning(f'window not fitted: {error}',
                                  throttle_duration_sec=WARN_THROTTLE_S)

    def publish_log_fit(self, p: dict[str, Any]) -> None:
        """Fit log_path at start and publish it; ConfigError if it cannot be fitted."""
        try:
            log = read_log(resolve_path(p['log_path']), **self.log_options(p['log_topic']))
            if self.kinematics is not None:
                rigid = rb.fit_rigid_body(log, self.kinematics, gap_factor=p['gap_factor'],
                                          robust=p['robust'])
                self.rigid_publisher.publish(rigid_body_message(rigid, log.times[-1]))
                self.get_logger().info(f'{p["log_path"]}: {len(log)} samples fitted as a rigid '
                                       f'body, published on {SYSID_RIGID_BODY_TOPIC}')
                return
            result = fit_log(log, p['log_method'], **self.fit_options(p['log_method']))
        except (LogError, ValueError) as error:
            raise ConfigError(f'log_path: {error}') from None
        self.estimates_publisher.publish(estimates_message(result, log.times[-1]))
        self.get_logger().info(f'{p["log_path"]}: {len(log)} samples fitted by '
                               f'{result.method}, published on {SYSID_ESTIMATES_TOPIC}')

    def log_options(self, topic: str) -> dict[str, Any]:
        """Return read_log's options for a bag: its topic, the torque source."""
        options = {'topic': topic or DEFAULT_TOPIC}
        if self.values['effort_from_command']:
            options.update(effort_topic=DEFAULT_EFFORT_TOPIC, command_joints=self.names)
        return options

    async def in_worker(self, work: Callable, request: Any, response: Any) -> Any:
        """
        Run ``work(request, response)`` in a worker thread and await its response.

        The executor goes on meanwhile. An unforeseen exception answers success=false with it.
        """
        future = Future(executor=self.executor)
        future.add_done_callback(_wake)     # completion wakes the executor to resume us

        def run() -> None:
            try:
                future.set_result(work(request, response))
            except Exception as error:      # a bug: answer it, keep serving
                self.get_logger().error(f'{work.__name__}: {type(error).__name__}: {error}')
                response.success = False
                response.message = f'internal error: {type(error).__name__}: {error}'
                future.set_result(response)

        self.workers.submit(run)
        return await future

    async def on_fit(self, request: FitDynamics.Request,
                     response: FitDynamics.Response) -> FitDynamics.Response:
        """Fit the window or a log now, in a worker thread."""
        return await self.in_worker(self.fit_request, request, response)

    def fit_request(self, request: FitDynamics.Request,
                    response: FitDynamics.Response) -> FitDynamics.Response:
        """Fit the window or a log; success=false with the reason when it cannot."""
        method = request.method or 'ls'
        model = request.model or 'per-joint'
        try:
            if model not in MODELS:
                raise ValueError(f'unknown model {model!r} (use one of {", ".join(MODELS)})')
            if model == 'rigid-body' and request.method:
                raise ValueError('method applies to the per-joint model only')
            if request.log_path:
                log = read_log(resolve_path(request.log_path),
                               **self.log_options(request.topic))
            else:
                with self.condition:
                    log = self.window.log()
            if model == 'rigid-body':
                rigid = rb.fit_rigid_body(log, self.kinematics or rb.arm_model(self.arm),
                                          gap_factor=self.values['gap_factor'],
                                          robust=request.robust)
                response.success = True
                response.message = '; '.join(rigid.warnings + log.notes)
                response.rigid_body = rigid_body_message(rigid, log.times[-1])
                return response
            # The arm's joints that the log has (all of them for the window), else the log's.
            joints = [name for name in self.names if name in log.joint_names] or None
            result = fit_log(log, method, joints=joints, **self.fit_options(
                method, coulomb=request.coulomb, robust=request.robust))
        except (LogError, ValueError) as error:
            response.success, response.message = False, str(error)
            return response
        response.success = True
        response.message = '; '.join(result.warnings + log.notes)
        response.estimates = estimates_message(result, log.times[-1])
        return response

    # --- experiments ---------------------------------------------------------------------------

    def on_goal(self, _goal: RunExperiments.Goal) -> GoalResponse:
        """Accept a goal unless a run goes on (its run lock is released when the run ends)."""
        if not self.run_lock.acquire(blocking=False):
            self.get_logger().warning('run_experiments: goal rejected, a run is going on')
            return GoalResponse.REJECT
        self.cancelled.clear()
        return GoalResponse.ACCEPT

    def on_cancel(self, _goal: ServerGoalHandle) -> CancelResponse:
        """Accept: the run stops at the next sample, the arm holds, the result has the rest."""
        self.cancelled.set()
        with self.condition:
            self.condition.notify_all()
        return CancelResponse.ACCEPT

    async def on_execute(self, goal: ServerGoalHandle) -> RunExperiments.Result:
        """Run the experiments in a worker thread; end the goal as the run ended."""
        with self.condition:
            self.progress = Progress()
        self.goal = goal
        result = await self.in_worker(self.run_and_release, goal.request,
                                      RunExperiments.Result())
        if result.success:
            goal.succeed()
        elif goal.is_cancel_requested:
            goal.canceled()
        else:
            goal.abort()
        self.goal = None
        return result

    def run_and_release(self, request: RunExperiments.Goal,
                        result: RunExperiments.Result) -> RunExperiments.Result:
        """Run the experiments, then release the run lock (taken by the goal callback)."""
        try:
            return self.run_experiments(request, result)
        finally:
            self.run_lock.release()

    def send_feedback(self) -> None:
        """Publish the goal's feedback (on the timer and at each phase); nothing without one."""
        goal = self.goal
        if goal is None:
            return
        with self.condition:
            self.progress.update(self.recorder)
            feedback = self.progress.feedback()
        goal.publish_feedback(feedback)

    def plan_progress(self, start: float, planned: float) -> None:
        """Take the schedule's start and planned length [s] (stream time), and report them."""
        with self.condition:
            self.progress.start, self.progress.planned = start, planned
        self.send_feedback()

    def run_experiments(self, request: RunExperiments.Goal,
                        response: RunExperiments.Result) -> RunExperiments.Result:
        """Check the goal, drive the arm, fit, record; see the module docstring."""
        joints = list(request.joints) or self.names
        unknown = [name for name in joints if name not in self.names]
        problem = (f'unknown joint(s) {", ".join(unknown)} (the arm has '
                   f'{", ".join(self.names)})' if unknown else
                   'effort_from_command is set: the experiments need JointState.effort'
                   if self.values['effort_from_command'] else
                   f'record_path {request.record_path} exists already'
                   if request.record_path and pathlib.Path(request.record_path).exists()
                   else None)
        if problem is None:
            try:
                settings = experiment_settings(self.values)
            except ValueError as error:
                problem = f'experiment.{error}'
        if problem:
            response.success, response.message = False, problem
            return response
        moving = np.array([name in joints for name in self.names])
        windows: list[ex.PhaseWindow] = []
        excluded: list[ex.PhaseWindow] = []
        with self.condition:
            self.recorder = Recorder()
        self.send_feedback()
        stopped = ''
        try:
            try:
                self.drive(settings, moving, request.excitation, windows, excluded)
            except RunStopped as error:     # cancelled, or the node stops: answer what came
                stopped = f'experiments stopped: {error}; '
            with self.condition:
                recording, self.recorder = self.recorder, None
            log = recording.log(self.names, windows)
        except (RunAborted, ValueError) as error:
            with self.condition:
                self.recorder = None
            response.success = False
            response.message = f'{stopped or "experiments stopped: "}{error}'
            return response
        self.answer(log, excluded, joints, request.record_path, response)
        if stopped:
            response.success, response.message = False, stopped + response.message
        return response

    def drive(self, settings: ex.ExperimentSettings, moving: np.ndarray, excitation: bool,
              windows: list[ex.PhaseWindow], excluded: list[ex.PhaseWindow]) -> None:
        """
        Command the experiments, following them in the stream.

        Fills ``windows`` with each phase window as it ends and ``excluded`` with the stretches
        least squares leaves out (the torque steps and their braking). The excitation is
        designed, in a worker, while the steps run: from a least-squares fit of the holds and
        velocity runs (the packaged model where it has no value) to stay within the torque
        limits.
        """
        self.wait_until(lambda r: len(r) > 0, 'waiting for a first joint state')
        start, centre = self.latest()
        joints = [name for name, m in zip(self.names, moving) if m]
        designer = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        try:
            plan = ex.motion_plan(self.arm, centre, moving, settings, start)
            self.plan_progress(start, planned_seconds(plan, settings, excitation))
            self.follow(plan, windows, 'holds and velocity runs')
            if excitation:
                design = designer.submit(self.design_excitation, self.recorder_log(windows),
                                         joints, centre, moving, settings)
            for direction in (1.0, -1.0):
                self.torque_step(settings, moving, direction, centre, windows, excluded)
            if excitation:
                plan = ex.excitation_plan(design.result(), settings, self.latest()[0])
                self.plan_progress(start, plan.end - start)
                self.follow(plan, windows, 'the excitation')
            self.command_positions(centre)
            self.plan_progress(start, self.latest()[0] - start)     # done: all of it
        except BaseException:
            self.announce(ex.PHASE_NONE)
            with self.condition:
                latest = self.recorder.positions[-1]
            self.command_positions(np.clip(latest, self.arm.lower, self.arm.upper))
            raise
        finally:
            designer.shutdown(wait=False, cancel_futures=True)

    def design_excitation(self, log: JointLog, joints: list[str], centre: np.ndarray,
                          moving: np.ndarray, settings: ex.ExperimentSettings
                          ) -> ex.FourierExcitation:
        """Design the excitation with a model fitted to ``log`` (the packaged one as fallback)."""
        try:
            fit = fit_log(log, 'ls', joints=joints, **self.fit_options('ls'))
        except (LogError, ValueError):
            fit = None
        model = ex.model_for_excitation(fit, load_dynamics(), self.names)
        return ex.design_excitation(self.arm, model, centre, moving, settings)

    def recorder_log(self, windows: Sequence[ex.PhaseWindow]) -> JointLog:
        """Return the recording so far as a labelled log."""
        with self.condition:
            return self.recorder.log(self.names, windows)

    def torque_step(self, settings: ex.ExperimentSettings, moving: np.ndarray,
                    direction: float, centre: np.ndarray, windows: list[ex.PhaseWindow],
                    excluded: list[ex.PhaseWindow]) -> None:
        """
        From rest at the centre, step the torque, brake, come back.

        Its stretch goes into ``excluded`` from the command on: to the end of the recording
        while it runs (a step cut short is left out whole), then to the end of its return.
        """
        rest = self.wait_at_rest(centre, settings, 'settling before a torque step')
        with self.condition:
            holding = self.recorder.mean_effort(rest)
            first = len(self.recorder)
        command = ex.step_torques(self.arm, holding, moving, settings, direction)
        claimed = self.claim_effort_joints([n for n, m in zip(self.names, moving) if m])
        sent = self.latest()[0]
        excluded.append(ex.PhaseWindow(ex.PHASE_TORQUE_STEP, sent, math.inf))
        self.effort_publisher.publish(Float64MultiArray(
            data=(command[moving] if claimed else command).tolist()))

        def stepped(r: Recorder) -> bool:
            if r.latest_time > sent + STEP_RESPONSE_TIMEOUT_S and not any(
                    ex.step_started(e, holding, command, moving) for e in r.efforts[first:]):
                raise RunAborted(f'the arm did not take the effort command on '
                                 f'{EFFORT_COMMAND_TOPIC} within {STEP_RESPONSE_TIMEOUT_S} s '
                                 '(is an effort controller active?)')
            return any(ex.step_started(e, holding, command, moving) for e in r.efforts[first:])

        self.wait_until(stepped, 'waiting for the torque step')
        with self.condition:
            index = next(i for i in range(first, len(self.recorder))
                         if ex.step_started(self.recorder.efforts[i], holding, command, moving))
            begin = self.recorder.times[index]
        window = ex.step_window(begin, settings)
        self.announce(window.label)
        self.wait_until(lambda r: r.latest_time >= window.end, 'the torque step')
        self.command_positions(centre)
        if claimed:
            self.claim_effort_joints(['all'])
        self.announce(ex.PHASE_NONE)
        windows.append(window)
        back = window.end + settings.return_time
        self.wait_until(lambda r: r.latest_time >= back, 'braking after a torque step')
        excluded[-1] = ex.PhaseWindow(ex.PHASE_TORQUE_STEP, sent, back)

    def wait_at_rest(self, centre: np.ndarray, settings: ex.ExperimentSettings,
                     what: str) -> float:
        """
        Wait (in stream time) until the arm has stood at ``centre`` for half a settle_time.

        At least settle_time from now; a torque step's holding torque is measured over that
        last half. Returns the stamp [s] the still stretch starts at. RunAborted when the arm is
        not at rest within REST_LIMIT_S more.
        """
        start = self.latest()[0]
        still = settings.settle_time / 2.0
        deadline = start + settings.settle_time + REST_LIMIT_S

        def rested(r: Recorder) -> bool:
            if r.latest_time > deadline:
                raise RunAborted(f'the arm did not come to rest at its centre within '
                                 f'{settings.settle_time + REST_LIMIT_S:g} s ({what})')
            if r.latest_time < start + settings.settle_time:
                return False
            since = int(np.searchsorted(r.times, r.latest_time - still))
            return float(np.max(np.abs(np.array(r.positions[since:]) - centre))) < REST_RAD

        self.wait_until(rested, what)
        return self.latest()[0] - still

    def claim_effort_joints(self, joints: list[str]) -> bool:
        """
        Point the effort controller at ``joints`` (``experiment.effort_joints_node``).

        Returns False when no node is set (every joint then takes effort commands). RunAborted
        when the node does not answer within sample_timeout or refuses.
        """
        if self.effort_joints_client is None:
            return False
        client, timeout = self.effort_joints_client, self.values['sample_timeout']
        if not client.wait_for_service(timeout_sec=timeout):
            raise RunAborted(f'{client.srv_name} is not available within {timeout:g} s: is the '
                             'mock running? (for another arm, set experiment.effort_joints_node '
                             'to an empty string)')
        done = threading.Event()
        future = client.call_async(SetParameters.Request(parameters=[
            Parameter('effort_joints', value=joints).to_parameter_msg()]))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout) or future.result() is None:
            client.remove_pending_request(future)
            raise RunAborted(f'no answer from {client.srv_name} within {timeout:g} s')
        result = future.result().results[0]
        if not result.successful:
            raise RunAborted(f'{client.srv_name} refused effort_joints {joints}: {result.reason}')
        return True

    def follow(self, plan: ex.TrajectoryPlan, windows: list[ex.PhaseWindow],
               what: str) -> None:
        """Send a trajectory plan and follow it to its end, announcing its phases."""
        self.trajectory_publisher.publish(trajectory_message(plan, self.names))
        for window in plan.phases:
            self.wait_until(lambda r: r.latest_time >= window.begin, what)
            self.announce(window.label)
            self.wait_until(lambda r: r.latest_time >= window.end, what)
            self.announce(ex.PHASE_NONE)
            windows.append(window)
        self.wait_until(lambda r: r.latest_time >= plan.end, what)

    def latest(self) -> tuple[float, np.ndarray]:
        """Return the latest recorded sample's stamp [s] and positions [rad]."""
        with self.condition:
            return self.recorder.times[-1], self.recorder.positions[-1]

    def wait_until(self, predicate: Callable[[Recorder], bool], what: str) -> None:
        """
        Wait until ``predicate(recording)`` holds, re-checked at each new sample.

        RunAborted when no sample comes for sample_timeout wall seconds; RunStopped when the
        goal is cancelled or the node stops.
        """
        timeout = self.values['sample_timeout']
        with self.condition:
            while not predicate(self.recorder):
                count = len(self.recorder)
                self.condition.wait_for(
                    lambda: len(self.recorder) > count or self.stop_reason(), timeout)
                if self.stop_reason():
                    raise RunStopped(self.stop_reason())
                if len(self.recorder) == count:
                    raise RunAborted(f'no joint_states for {timeout:g} s ({what}); is the arm '
                                     'running?')

    def stop_reason(self) -> str:
        """Return why a run must stop now ('' when it need not)."""
        return ('the node is shutting down' if self.stopping.is_set() else
                'cancelled' if self.cancelled.is_set() else '')

    def announce(self, label: str) -> None:
        """Publish the phase label of the samples from now on (also as the goal's feedback)."""
        self.phase_publisher.publish(String(data=label))
        with self.condition:
            self.progress.phase = label
        self.send_feedback()

    def command_positions(self, positions: np.ndarray) -> None:
        """Send a position command (hold there)."""
        self.position_publisher.publish(Float64MultiArray(data=np.asarray(positions).tolist()))

    def answer(self, log: JointLog, excluded: Sequence[ex.PhaseWindow], joints: list[str],
               record_path: str, response: RunExperiments.Result) -> RunExperiments.Result:
        """Fit the recording both ways, write it if asked, and fill the result."""
        problems = []
        notes = [f'{len(log)} samples over {log.times[-1] - log.times[0]:.3g} s; least squares '
                 f'leaves out the {len(excluded)} torque steps and their braking (a torque '
                 'jump between two samples cannot be placed in time)']
        rest = log.rows(ex.outside(log.times, excluded))
        for method, field in (('experiments', 'experiments'), ('ls', 'least_squares')):
            try:
                result = fit_log(log if method == 'experiments' else rest, method,
                                 joints=joints, **self.fit_options(method))
            except (LogError, ValueError) as error:
                problems.append(f'{method}: {error}')
                continue
            setattr(response, field, estimates_message(result, log.times[-1]))
            notes += [f'{method}: {warning}' for warning in result.warnings]
        if record_path:
            try:
                write_bag(log, record_path)
                notes.append(f'recorded to {record_path}')
            except LogError as error:
                problems.append(str(error))
        response.success = not problems
        response.message = '; '.join(problems + notes)
        return response

    # --- shutdown ------------------------------------------------------------------------------

    def finish_work(self) -> Callable[[], bool]:
        """
        Stop a run (the arm is told to hold); returns whether its goal has ended.

        :func:`~arm_kinematics.ros.common.run_node` calls it on a stop signal and spins until
        then, so that the goal is aborted with what was recorded, its result sent.
        """
        self.stop_run()
        return lambda: self.goal is None and not self.run_lock.locked()

    def stop_run(self) -> None:
        """Ask a run to stop at its next wait."""
        self.stopping.set()
        with self.condition:
            self.condition.notify_all()

    def destroy_node(self) -> None:
        """Stop a run (the arm is told to hold) and the fitting worker, then the node."""
        self.stop_run()
        if self.run_lock.acquire(timeout=STOP_TIMEOUT_S):
            self.run_lock.release()
        self.fitter.shutdown(wait=True, cancel_futures=True)
        self.workers.shutdown(wait=False, cancel_futures=True)
        self.action_server.destroy()
        super().destroy_node()


def experiment_settings(values: dict[str, Any]) -> ex.ExperimentSettings:
    """Build the experiment settings from the ``experiment.*`` parameters (ValueError)."""
    prefix = 'experiment.'
    fields = {name[len(prefix):]: value for name, value in values.items()
              if name.startswith(prefix)
              and name not in (prefix + 'initial_window', prefix + 'effort_joints_node')}
    return ex.ExperimentSettings(**fields)


def _wake(_: Future) -> None:
    """Do nothing: being scheduled wakes the executor."""


def _refuse(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


def estimates_message(result: FitResult, stamp: float) -> DynamicsEstimates:
    """
    Build DynamicsEstimates from a fit, stamped ``stamp`` [s] (its last sample's time).

    A parameter not identified, or Coulomb when not fitted, is NaN with a NaN stderr.
    """
    message = DynamicsEstimates(model='per-joint', method=result.method)
    message.header.stamp = time_message(stamp)
    for fit in result.joints:
        joint = JointEstimate(joint_name=fit.joint, r2=float(fit.r2), rmse=float(fit.rmse),
                              samples=int(fit.samples), warnings=list(fit.warnings))
        for name in ('inertia', 'damping', 'gravity_cos', 'gravity_sin', 'coulomb'):
            estimate = fit.parameters.get(name)
            setattr(joint, name, estimate.value if estimate else math.nan)
            setattr(joint, name + '_stderr', estimate.stderr if estimate else math.nan)
        message.joints.append(joint)
    return message


def rigid_body_message(result: rb.RigidBodyFit, stamp: float) -> RigidBodyEstimates:
    """Build RigidBodyEstimates from a fit, stamped ``stamp`` [s] (its last sample's time)."""
    message = RigidBodyEstimates(
        model=rb.MODEL_NAME, method=result.method, joint_names=list(result.joint_names),
        parameter_names=[result.base.names[c] for c in result.base.independent],
        combinations=result.base.describe(), values=result.values.tolist(),
        stderr=result.stderr.tolist(), rmse=result.rmse.tolist(), r2=result.r2.tolist(),
        condition=float(result.condition), samples=int(result.samples),
        warnings=list(result.warnings))
    message.header.stamp = time_message(stamp)
    return message


def main(args=None) -> int:
    """
    Entry point of ``sysid_node``: spin until Ctrl-C (SIGINT) or SIGTERM.

    The one shutdown path of every node (:func:`~arm_kinematics.ros.common.run_node`): the
    signal only asks the node to stop, and destroy_node stops a run in progress first, so the
    arm is still told to hold.
    """
    return run_node(SysIdNode, args)


if __name__ == '__main__':
    sys.exit(main())
