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
worker thread (one at a time, a period skipped while one runs); a window that cannot be fitted
yet (LogError, ValueError: too few samples, not enough excitation on a joint) is said once at
INFO, and again only after a fit, and nothing is published; an estimate outside physics (a
negative inertia, ...) is logged once as a warning, as it is in the message's warnings. With
``log_path`` the node fits that log at start and publishes the result first; a log it cannot
fit stops it (exit 1).

With ``model`` rigid-body (read-only) the live fit is the whole arm's instead: every new sample
goes into the rigid-body normal equations
(:class:`~arm_kinematics.identification.rigid_body.LiveRigidBodyFit`, memory bounded), solved
every ``publish_period`` s in the worker and published on ``sysid/rigid_body_estimates``
(arm_kinematics_interfaces/RigidBodyEstimates, latched as the estimates). After each fit
``sysid/torque`` (TorqueComparison) carries the measured beside the predicted torque, at most
TORQUE_POINTS samples, for plots. ``urdf_path``: that URDF's kinematics and joints (any arm:
the joint states are read by its joint names; the experiments, which drive the arm of the arm
parameters, are then refused unless its joints are those). ``transmission_path``: how
actuators drive the joints (``sysid fit --transmission``'s YAML; the URDF's ros2_control
transmissions are read too, the file winning where both describe a joint). With ``log_path``
the live fit takes that fit's differentiator window and Coulomb model (both chosen from the
data), else SG_WINDOW and a sharp sign. A file that cannot be read or used stops the node at
start (exit 1, naming the parameter); both are read-only.

A service and an action:

* ``sysid/fit`` (service FitDynamics): fit the window or ``log_path`` now, by ``model``
  per-joint (``method`` 'ls' when empty) or rigid-body (answered in ``rigid_body``); ``topic``
  in a bag; success=false with the reason for a bad log or option. In a worker thread, awaited,
  so the single-threaded executor goes on taking in the joint states.
* ``sysid/run_experiments`` (action RunExperiments): doc/derivation.md's experiments, optionally
  a Fourier excitation, run by an
  :class:`~arm_kinematics.identification.runner.ExperimentRunner` (which says what to command
  when, records, and fits both ways: see it). This node only wires it up: each joint state
  goes to ``runner.on_sample`` and the commands it answers go out on
  ``joint_trajectory_controller/joint_trajectory``, ``forward_effort_controller/commands``
  and ``forward_position_controller/commands``, its claims of effort joints to
  ``experiment.effort_joints_node``'s ``effort_joints`` (SetParameters), its phases on
  ``sysid/phase`` (std_msgs/String, '' between phases) and in the goal's feedback (also every
  FEEDBACK_PERIOD_S wall seconds, with the share of the planned schedule done, in stream
  time); the result has both tables, and the recording is written whole as a rosbag2 mcap at
  ``record_path``. The run lives in the executor's thread (the runner is never shared); only
  the excitation's design and the final fits go to the worker threads. What only wall time
  shows ends a run here: no joint state for
  ``sample_timeout`` s, a claim not answered within it (the arm is then told to hold). One
  goal at a time: a second one while a run goes on is rejected. Cancelled, or stopped by the
  node's shutdown (the goal is then aborted), the arm is told to hold where it is and the
  result (success=false, the message saying why) has the fits of what was recorded so far.
  Aborted with the reason (success=false): unknown joints, ``effort_from_command`` (the holds
  and runs are under position control, whose torque only JointState.effort carries), an
  existing record_path, and whatever the runner fails on (a plan outside the limits, an arm
  that does not take the effort command or come to rest). The window is not fitted on the
  timer during a run.

Every fit treats a step between joint states longer than ``gap_factor`` median steps as a gap
(a dropped message makes two steps): nothing is differentiated across it. At 0, the default,
each fit takes its own, as ``sysid fit`` does: per-joint filters.GAP_FACTOR after filling short
runs of dropped samples, rigid-body timing.HOLE_GAP_FACTOR on the true stamps (the live
rigid-body fit, which neither fills nor reads true stamps, cuts at every dropped message).
Parameters are declared with descriptors (``PARAMETERS``); run-time changes are validated and
refused with a reason.
"""

from __future__ import annotations

import concurrent.futures
import math
import pathlib
import sys
import threading
import time
from typing import Any, Callable, Optional, Sequence

from arm_kinematics.core.config import ConfigError
from arm_kinematics.core.joint_state import JointStateError, NonFiniteJointError, select_positions
from arm_kinematics.core.monitor import StreamPace
from arm_kinematics.core.names import (
    EFFORT_COMMAND_TOPIC, JOINT_STATES_TOPIC, MOCK_HARDWARE_NODE, NS_PER_S,
    POSITION_COMMAND_TOPIC, stamp_seconds, SYSID_ESTIMATES_TOPIC, SYSID_FIT_SERVICE, SYSID_NODE,
    SYSID_PHASE_TOPIC, SYSID_RIGID_BODY_TOPIC, SYSID_RUN_ACTION, SYSID_TORQUE_TOPIC,
    TRAJECTORY_TOPIC)
from arm_kinematics.identification import experiments as ex, rigid_body as rb, transmission as tr
from arm_kinematics.identification.filters import GAP_FACTOR
from arm_kinematics.identification.models import DEFAULT_MODEL, MODELS
from arm_kinematics.identification.per_joint import (
    DEFAULT_WINDOW_SAMPLES, fit_log, FitResult, implausible, INITIAL_WINDOW, METHODS,
    SampleWindow, torque_prediction)
from arm_kinematics.identification.per_joint_model import PerJointModel
from arm_kinematics.identification.runner import (
    ClaimEffortJoints, EffortCommand, ExperimentRunner, Step, TrajectoryCommand)
from arm_kinematics.identification.timing import HOLE_GAP_FACTOR
from arm_kinematics.logs.joint_log import (
    DEFAULT_EFFORT_TOPIC, DEFAULT_TOPIC, JointLog, LogError, read_log)
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, LATCHED_QOS,
    overridable,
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
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

# Latched: the latest estimates reach subscribers that join later.
ESTIMATES_QOS = LATCHED_QOS
# The torque plot's latest stretch: reliable, the latest only.
TORQUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE)
TORQUE_POINTS = 500           # sysid/torque: at most this many samples (decimated)
TORQUE_SECONDS = 10.0         # ... of the latest stretch of the window [s]
SERVICE_WORKERS = 2           # a fit and a run's excitation design or answer at once
FEEDBACK_PERIOD_S = 0.5       # wall seconds between a run's progress feedbacks
WATCHDOG_PERIOD_S = 0.1       # wall seconds between a run's checks for overdue samples, claims
JOINT_STATE_BATCH = 100       # joint states taken per callback beyond its own (on_joint_state)

EXPERIMENT_DEFAULTS = ex.ExperimentSettings()
# name: (default, description, read_only)
PARAMETERS = {
    'window_samples': (DEFAULT_WINDOW_SAMPLES, 'live samples kept in the sliding window', True),
    'model': (DEFAULT_MODEL, "the live fit and log_path's: 'per-joint' (each joint alone, on "
              f"{SYSID_ESTIMATES_TOPIC}) or 'rigid-body' (the whole arm's base parameters, summed "
              f'as the samples come, on {SYSID_RIGID_BODY_TOPIC}); rigid_body is rigid-body',
              True),
    'urdf_path': ('', "rigid-body: this URDF's kinematics and joints instead of the arm "
                  "parameters' (an absolute path or package://<package>/<path>)", True),
    'transmission_path': ('', 'rigid-body: how actuators drive the joints, a YAML file as sysid '
                          "fit --transmission's (the URDF's ros2_control transmissions are read "
                          'too; the file wins where both describe a joint): an absolute path or '
                          'package://<package>/<path>', True),
    'min_samples': (1000, 'fewest samples in the window before it is fitted and published',
                    False),
    'publish_period': (1.0, 'wall seconds between fits of the window published on '
                       f'{SYSID_ESTIMATES_TOPIC}; 0: off', False),
    'effort_from_command': (False, f'take the torque from {EFFORT_COMMAND_TOPIC} '
                            'instead of JointState.effort (live and logs)', True),
    'gap_factor': (0.0, 'a step between joint states over this many median steps is a gap, not '
                   'differentiated across (a dropped message makes 2); 0: each fit its own, as '
                   f'sysid fit (per-joint {GAP_FACTOR:g} after filling short drops, rigid-body '
                   f'{HOLE_GAP_FACTOR:g} on the true stamps)', False),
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
                             'after the latest joint state [s] (stream time: enough for the '
                             'trajectory to reach the arm, x the real-time factor in sim)',
                             False),
    'experiment.initial_window': (INITIAL_WINDOW, 'torque step: I from a quadratic over this '
                                  'long after the step [s]', False),
    'experiment.effort_joints_node': (MOCK_HARDWARE_NODE, "torque steps: set this node's "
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
    'publish_period': (0.0, HOUR_S), 'gap_factor': (0.0, 1000.0),
    'sample_timeout': (0.0, HOUR_S), 'experiment.hold_time': (0.0, HOUR_S),
    'experiment.settle_time': (0.0, HOUR_S), 'experiment.speed_fraction': (0.0, 1.0),
    'experiment.ramp_time': (0.0, HOUR_S), 'experiment.cruise_time': (0.0, HOUR_S),
    'experiment.step_torque_fraction': (0.0, 1.0), 'experiment.step_time': (0.0, HOUR_S),
    'experiment.return_time': (0.0, HOUR_S), 'experiment.excitation_seconds': (0.0, HOUR_S),
    'experiment.excitation_seed': (0, 2 ** 31 - 1), 'experiment.lead_time': (0.0, HOUR_S),
    'experiment.initial_window': (0.0, 1.0),
}


class SysIdNode(Node):
    """Joint states in; dynamics estimates out, on a timer and on request; experiments."""

    NODE_NAME = SYSID_NODE

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.names = list(self.arm.joint_names)
        self.kind = None
        self.kinematics = None                  # rigid-body: the kinematics, joints and drives
        self.transmission: Optional[tr.Transmission] = None
        p = {name: declare_parameter(self, name, default, text, read_only, LIMITS.get(name))
             for name, (default, text, read_only) in PARAMETERS.items()}
        self.values = dict(p)
        self.check_startup(p)
        self.lock = threading.Lock()            # the window, between executor and workers
        self.unfitted: Optional[str] = None     # why the window cannot be fitted, once said
        self.implausible_logged: set[tuple[str, str]] = set()   # (joint, parameter) said
        self.window = SampleWindow(self.names, p['window_samples'])
        self.pace = StreamPace()        # of joint_states: when a run's trajectories start
        self.commanded: Optional[np.ndarray] = None
        self.stopping = threading.Event()
        # A run of the experiments (all in the executor's thread but for its workers' parts).
        self.busy = False                       # a goal is accepted, until it has ended
        self.runner: Optional[ExperimentRunner] = None
        self.goal: Optional[ServerGoalHandle] = None
        self.ended: Optional[Future] = None     # done when the runner has finished
        self.last_sample = -math.inf            # monotonic time of the run's latest sample [s]
        self.claiming: Optional[list[str]] = None   # the effort joints asked for, till answered
        self.claim_future: Optional[Future] = None
        self.claim_deadline = math.inf
        self.fitter = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix='sysid_fit')
        self.workers = concurrent.futures.ThreadPoolExecutor(
            max_workers=SERVICE_WORKERS, thread_name_prefix='sysid_service')
        self.pending: Optional[concurrent.futures.Future] = None
        self.timer = None
        self.live: Optional[rb.LiveRigidBodyFit] = None
        self.live_batch: list[tuple] = []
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
        self.joint_states = self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self.on_joint_state, **overridable(JOINT_STATE_QOS))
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
        self.create_timer(WATCHDOG_PERIOD_S, self.on_watchdog, clock=steady_clock())
        self.add_on_set_parameters_callback(self.check_parameters)
        self.add_post_set_parameters_callback(self.apply_parameters)
        fitted = self.publish_log_fit(p) if p['log_path'] else None
        if self.kind.whole_arm:     # the whole arm's normal equations, summed live
            self.live = self.live_fit(fitted)
        self.reset_timer()
        self.get_logger().info(
            f'window of {p["window_samples"]} samples, torque from '
            + (EFFORT_COMMAND_TOPIC if p['effort_from_command']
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
        try:
            kind = MODELS.get(p['model'])
        except ValueError as error:
            raise ConfigError(str(error)) from None
        for name in ('urdf_path', 'transmission_path'):
            if p[name] and not kind.whole_arm:
                raise ConfigError(f'{name} applies to model '
                                  f'{" or ".join(k.name for k in MODELS if k.whole_arm)} only')
        self.kind = kind
        if kind.whole_arm:
            self.load_kinematics(p)
        result = self.check_parameters([Parameter(name, value=p[name]) for name in p])
        if not result.successful:
            raise ConfigError(result.reason)

    def load_kinematics(self, p: dict[str, Any]) -> None:
        """
        Read the whole-arm model's kinematics, joints and transmission (ConfigError naming them).

        The URDF's joints become the node's: the joint states are read by those names.
        """
        urdf = resolve_path(p['urdf_path']) if p['urdf_path'] else None
        try:
            self.kinematics = self.kind.kinematics(self.arm, urdf)
        except ValueError as error:
            raise ConfigError(f'urdf_path: {error}') from None
        self.names = list(self.kinematics.names[1:])
        warnings: list[str] = []
        path = resolve_path(p['transmission_path']) if p['transmission_path'] else None
        try:
            self.transmission = tr.load(path, urdf, warnings)
            tr.complete(self.transmission, self.names)  # only the kinematics' joints
        except tr.TransmissionError as error:
            raise ConfigError(f'{"transmission_path" if path else "urdf_path"}: '
                              f'{error}') from None
        for warning in warnings:
            self.get_logger().warning(f'transmission_path: {warning}')
        if self.transmission is not None:
            others = len(self.names) - len(self.transmission.joints)
            self.get_logger().info(
                f'transmission: {len(self.transmission.actuators)} actuators drive '
                f'{", ".join(self.transmission.joints)}'
                + (f', {others} other joint(s) 1:1' if others else ''))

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
            if name == 'gap_factor' and not (math.isfinite(value)
                                             and (value == 0.0 or value > 1.0)):
                return _refuse(f'{name} must be 0 (each fit its own) or finite and > 1')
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
        """
        Take this joint state and those queued behind it (at most JOINT_STATE_BATCH more).

        The executor rebuilds its wait set in Python for every callback it runs, about half the
        CPU of a sample at the mock's 1 kHz (100 Hz sim time at x10); behind on a busy machine,
        one callback per queued message could not catch up and the subscription's queue dropped
        samples in bursts, hundreds a run (and each dropped stretch of a torque step or a
        velocity run moves the experiments' estimates). A backlog is taken here in one go.
        """
        self.take_joint_state(message)
        handle = self.joint_states.handle
        for _ in range(JOINT_STATE_BATCH):
            with handle:
                taken = handle.take_message(JointState, False)
            if taken is None:
                return
            self.take_joint_state(taken[0])

    def take_joint_state(self, message: JointState) -> None:
        """Add one sample to the window (and give it to a run going on), or warn why not."""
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
            self.get_logger().warning(f'{JOINT_STATES_TOPIC}: {error}; sample ignored',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        stamp = message.header.stamp
        t = stamp_seconds(stamp)
        if t == 0.0:
            t = self.get_clock().now().nanoseconds / NS_PER_S
        with self.lock:
            if not self.window.append(t, q, tau, qd):
                self.get_logger().warning(
                    f'{JOINT_STATES_TOPIC}: stamp {t:.9f} s is not after the last one; sample '
                    'ignored', throttle_duration_sec=WARN_THROTTLE_S)
                return
            self.pace.arrived(t, time.monotonic())
            if self.live is not None:
                self.live_batch.append((t, q, tau, qd))
        if self.runner is not None and not self.runner.finished:
            self.last_sample = time.monotonic()
            self.on_run_step(self.runner.on_sample(t, q, qd, tau))

    # --- estimates -----------------------------------------------------------------------------

    def fit_options(self, method: str, **least_squares: Any) -> dict[str, Any]:
        """Return fit_log's options for ``method`` from the parameters (LS ones overridable)."""
        if method == 'experiments':     # LS options asked for are passed on, to be refused
            return {**self.gap_options(),
                    'initial_window': self.values['experiment.initial_window'],
                    **{name: value for name, value in least_squares.items() if value}}
        options = {'coulomb': self.values['coulomb'], 'robust': self.values['robust']}
        options.update(least_squares)
        return {**self.gap_options(), **options}

    def gap_options(self) -> dict[str, float]:
        """Return the fits' gap_factor: the parameter's, or at 0 none (each fit its own)."""
        gap = self.values['gap_factor']
        return {'gap_factor': gap} if gap > 0.0 else {}

    def rigid_body_options(self, robust: bool) -> dict[str, Any]:
        """Return the rigid-body fit's options: the gap, robust, the node's transmission."""
        drives = {} if self.kinematics is None else {'transmission': self.transmission}
        return {**self.gap_options(), 'robust': robust, **drives}

    def live_fit(self, fitted: Optional[Any]) -> rb.LiveRigidBodyFit:
        """
        Return the live rigid-body fit: log_path's window and Coulomb model, else the defaults.

        ``fitted``: log_path's RigidBodyFit, or None. The batch fit chooses both from the data
        (a noisy, fast real arm needs a shorter window than SG_WINDOW, and a Coulomb friction
        that reverses gradually); a stream cannot choose them before it is summed.
        """
        seeded = {} if fitted is None else {'window': fitted.settings['window']}
        live = rb.LiveRigidBodyFit(self.kinematics, transmission=self.transmission,
                                   **self.gap_options(), **seeded)
        if fitted is not None:      # as fit_rigid_body sets its own regressor's
            live.regressor.friction_velocity = fitted.settings['friction_velocity']
        return live

    def on_timer(self) -> None:
        """Hand a copy of the window to the worker, unless a fit or a run goes on, or too few."""
        if self.pending is not None and not self.pending.done() or self.busy:
            return
        with self.lock:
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
        self.note_fit({(fit.joint, name): text for fit in result.joints
                       for name, text in implausible(fit).items()})
        if not self.stopping.is_set():
            self.estimates_publisher.publish(estimates_message(result, log.times[-1]))
            self.publish_torque(PerJointModel.name, result.joints, times, measured, predicted)

    def fit_live_rigid_body(self, batch: list[tuple], log: JointLog) -> None:
        """Add the samples since the last fit to the rigid-body sums and publish (worker)."""
        if batch:
            times = np.array([b[0] for b in batch])
            velocity = None if any(b[3] is None for b in batch) else np.array(
                [b[3] for b in batch])
            self.live.add(times, np.array([b[1] for b in batch]), np.array([b[2] for b in batch]),
                          velocity)
        try:
            result = self.live.result()
        except LogError as error:      # not enough excitation yet
            self.warn_fit(error)
            return
        if result is None or self.stopping.is_set():
            return
        self.note_fit(rb.implausible_drives(result))
        recent = log.rows(log.times >= log.times[-1] - TORQUE_SECONDS)
        predicted = rb.predict_log(result, recent, self.kinematics)
        self.rigid_publisher.publish(rigid_body_message(result, log.times[-1]))
        self.publish_torque(self.kind.name, result.joint_names, recent.times,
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
        """Say once, at INFO, why the window cannot be fitted yet (again after a fit)."""
        if self.unfitted is None:
            self.unfitted = str(error)
            self.get_logger().info(f'window not fitted yet: {error}')

    def note_fit(self, found: dict[tuple[str, str], str]) -> None:
        """After a fit: log each estimate outside physics ({(joint, term): text}) once."""
        self.unfitted = None
        for key in found.keys() - self.implausible_logged:
            self.get_logger().warning(f'window fit: {found[key]}')
        self.implausible_logged = set(found)

    def publish_log_fit(self, p: dict[str, Any]) -> Any:
        """Fit log_path at start, publish and return the fit; ConfigError if it cannot be."""
        try:
            log = read_log(resolve_path(p['log_path']), **self.log_options(p['log_topic']))
            if self.kind.whole_arm:
                rigid = self.kind.fit(log, self.kinematics, **self.rigid_body_options(p['robust']))
                self.rigid_publisher.publish(rigid_body_message(rigid, log.times[-1]))
                self.get_logger().info(f'{p["log_path"]}: {len(log)} samples fitted as a rigid '
                                       f'body, published on {SYSID_RIGID_BODY_TOPIC}')
                return rigid
            result = fit_log(log, p['log_method'], **self.fit_options(p['log_method']))
        except (LogError, ValueError) as error:
            raise ConfigError(f'log_path: {error}') from None
        self.estimates_publisher.publish(estimates_message(result, log.times[-1]))
        self.get_logger().info(f'{p["log_path"]}: {len(log)} samples fitted by '
                               f'{result.method}, published on {SYSID_ESTIMATES_TOPIC}')
        return result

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
        model = request.model or DEFAULT_MODEL
        try:
            if model not in MODELS:
                raise ValueError(f'unknown model {model!r} (use one of '
                                 f'{", ".join(MODELS.names)})')
            kind = MODELS.get(model)
            if request.method and not kind.methods:
                raise ValueError('method applies to the '
                                 f'{" or ".join(k.name for k in MODELS if k.methods)} model only')
            if request.log_path:
                log = read_log(resolve_path(request.log_path),
                               **self.log_options(request.topic))
            else:
                with self.lock:
                    log = self.window.log()
            if kind.whole_arm:
                rigid = kind.fit(log, self.kinematics or kind.kinematics(self.arm),
                                 **self.rigid_body_options(request.robust))
                response.success = True
                response.message = '; '.join(rigid.warnings + log.notes)
                response.rigid_body = rigid_body_message(rigid, log.times[-1])
                return response
            # The arm's joints that the log has (all of them for the window), else the log's.
            joints = [name for name in self.names if name in log.joint_names] or None
            result = kind.fit(log, method=method, joints=joints, **self.fit_options(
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
        """Accept a goal unless a run goes on (busy until its goal has ended)."""
        if self.busy:
            self.get_logger().warning('run_experiments: goal rejected, a run is going on')
            return GoalResponse.REJECT
        self.busy = True
        return GoalResponse.ACCEPT

    def on_cancel(self, _goal: ServerGoalHandle) -> CancelResponse:
        """Accept: the arm is told to hold at once, the result has what was recorded."""
        self.stop_run('cancelled')
        return CancelResponse.ACCEPT

    async def on_execute(self, goal: ServerGoalHandle) -> RunExperiments.Result:
        """Run the goal's experiments on the joint states; end the goal as the run ended."""
        try:
            runner = self.new_runner(goal.request)
        except ValueError as error:
            result = RunExperiments.Result(success=False, message=str(error))
        else:
            self.ended = Future(executor=self.executor)
            self.ended.add_done_callback(_wake)   # wakes the executor to resume us
            self.runner, self.goal, self.last_sample = runner, goal, time.monotonic()
            self.send_feedback()
            if self.stopping.is_set() or goal.is_cancel_requested:
                self.stop_run('the node is shutting down' if self.stopping.is_set()
                              else 'cancelled')
            await self.ended                # on_run_step: the runner has finished
            result = await self.in_worker(self.answer, goal.request, RunExperiments.Result())
        self.runner = self.goal = None
        self.busy = False
        if result.success:
            goal.succeed()
        elif goal.is_cancel_requested:
            goal.canceled()
        else:
            goal.abort()
        return result

    def new_runner(self, request: RunExperiments.Goal) -> ExperimentRunner:
        """Return the runner of a goal; ValueError saying why it cannot run."""
        if self.names != list(self.arm.joint_names):
            raise ValueError(f'the experiments drive the arm of the arm parameters '
                             f'({", ".join(self.arm.joint_names)}); urdf_path\'s joints are '
                             f'{", ".join(self.names)}')
        try:
            settings = experiment_settings(self.values)
        except ValueError as error:
            raise ValueError(f'experiment.{error}') from None
        runner = ExperimentRunner(
            self.arm, settings, list(request.joints), request.excitation,
            fit_options={method: self.fit_options(method) for method in METHODS},
            claims=self.effort_joints_client is not None, submit=self.workers.submit,
            pace=self.pace)
        if self.values['effort_from_command']:
            raise ValueError('effort_from_command is set: the experiments need JointState.effort')
        if request.record_path and pathlib.Path(request.record_path).exists():
            raise ValueError(f'record_path {request.record_path} exists already')
        return runner

    def on_run_step(self, step: Step) -> None:
        """Send a runner's step: its commands, its phases; the goal goes on once it finished."""
        for command in step.commands:
            if isinstance(command, TrajectoryCommand):
                self.trajectory_publisher.publish(trajectory_message(command.plan, self.names))
            elif isinstance(command, ClaimEffortJoints):
                self.claim(list(command.joints))
            else:
                publisher = (self.effort_publisher if isinstance(command, EffortCommand)
                             else self.position_publisher)
                publisher.publish(Float64MultiArray(data=command.values.tolist()))
        for phase in step.phases:
            self.phase_publisher.publish(String(data=phase))
            self.send_feedback(phase)
        if self.runner.finished:
            self.claiming = self.claim_future = None
            self.send_feedback()
            self.ended.set_result(None)

    def stop_run(self, reason: str) -> None:
        """Stop a run going on: the arm is told to hold, the goal answers what was recorded."""
        if self.runner is not None and not self.runner.finished:
            self.on_run_step(self.runner.stop(reason))

    def claim(self, joints: list[str]) -> None:
        """Ask experiment.effort_joints_node to drive ``joints`` (once its service is up)."""
        self.claiming, self.claim_future = joints, None
        self.claim_deadline = time.monotonic() + self.values['sample_timeout']
        self.send_claim()

    def send_claim(self) -> None:
        """
        Send the claim once its service is up (answer: on_claim_answer), or fail the run.

        Each of the two waits, for the service and for its answer, may take sample_timeout.
        """
        client, timeout = self.effort_joints_client, self.values['sample_timeout']
        if self.claim_future is None and client.service_is_ready():
            self.claim_future = client.call_async(SetParameters.Request(parameters=[
                Parameter('effort_joints', value=self.claiming).to_parameter_msg()]))
            self.claim_future.add_done_callback(self.on_claim_answer)
            self.claim_deadline = time.monotonic() + timeout
        elif time.monotonic() > self.claim_deadline:
            if self.claim_future is None:
                reason = (f'{client.srv_name} is not available within {timeout:g} s: is the '
                          'mock running? (for another arm, set experiment.effort_joints_node '
                          'to an empty string)')
            else:
                client.remove_pending_request(self.claim_future)
                reason = f'no answer from {client.srv_name} within {timeout:g} s'
            self.on_run_step(self.runner.fail(reason))

    def on_claim_answer(self, future: Future) -> None:
        """Tell the runner the claim is done, or fail it with the refusal."""
        if future is not self.claim_future:
            return                      # given up on (on_watchdog), or the run has ended
        joints, self.claiming, self.claim_future = self.claiming, None, None
        answer = future.result().results[0]
        self.on_run_step(self.runner.claimed() if answer.successful else self.runner.fail(
            f'{self.effort_joints_client.srv_name} refused effort_joints {joints}: '
            f'{answer.reason}'))

    def on_watchdog(self) -> None:
        """Fail a run whose joint states are overdue (sample_timeout, wall); push its claim."""
        if self.runner is None or self.runner.finished:
            return
        timeout = self.values['sample_timeout']
        if time.monotonic() - self.last_sample > timeout:
            self.on_run_step(self.runner.fail(
                f'no {JOINT_STATES_TOPIC} for {timeout:g} s ({self.runner.waiting}); is the arm '
                'running?'))
        elif self.claiming is not None:
            self.send_claim()

    def send_feedback(self, phase: Optional[str] = None) -> None:
        """Publish the goal's feedback: the run's progress (its latest phase, or ``phase``)."""
        if self.goal is None:
            return
        progress = self.runner.progress
        self.goal.publish_feedback(RunExperiments.Feedback(
            phase=progress.phase if phase is None else phase, progress=progress.done,
            elapsed=progress.elapsed, samples=progress.samples))

    def answer(self, request: RunExperiments.Goal,
               response: RunExperiments.Result) -> RunExperiments.Result:
        """Fill the result from the finished run: both fits, record_path written (worker)."""
        result = self.runner.result(request.record_path)
        response.success, response.message = result.success, result.message
        if result.experiments is not None:
            response.experiments = estimates_message(result.experiments, result.stamp)
        if result.least_squares is not None:
            response.least_squares = estimates_message(result.least_squares, result.stamp)
        return response

    # --- shutdown ------------------------------------------------------------------------------

    def finish_work(self) -> Callable[[], bool]:
        """
        Stop a run (the arm is told to hold); returns whether its goal has ended.

        :func:`~arm_kinematics.ros.common.run_node` calls it on a stop signal and spins until
        then, so that the goal is aborted with what was recorded, its result sent.
        """
        self.stopping.set()
        self.stop_run('the node is shutting down')
        return lambda: not self.busy

    def destroy_node(self) -> None:
        """Stop a run (the arm is told to hold) and the fitting workers, then the node."""
        self.stopping.set()
        self.stop_run('the node is shutting down')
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
    message = DynamicsEstimates(model=PerJointModel.name, method=result.method)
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
