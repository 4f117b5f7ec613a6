"""
ROS glue shared by the nodes: arm parameters, QoS profiles, message helpers, main().

The math lives in the pure modules; this module only turns ROS parameters into an
:class:`~arm_kinematics.config.ArmConfig` and numbers into messages.
"""

from __future__ import annotations

import copy
import os
import pathlib
import sys
import time
from typing import Any, Callable, Optional, Sequence

from arm_kinematics.core.config import (
    ArmConfig, ConfigError, default_config, OPTIONAL_PER_JOINT_KEYS)
from arm_kinematics.ros import stopping
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions

# Joint states: sensor data (best effort, volatile), with room for bursts at 1-3 kHz. A
# best-effort subscription also receives from reliable publishers (ros2_control's broadcaster).
JOINT_STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=qos_profile_sensor_data.reliability,
    durability=qos_profile_sensor_data.durability)
# Commands and targets: reliable, the last 10 kept (as ros2_control's controllers).
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
# Poses, one per joint state: reliable, with room for 0.1 s of a 1 kHz stream.
POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE)
# Latched topics (robot_description, sysid's estimates): reliable, transient local, the latest
# one kept, so a late subscriber gets it (robot_state_publisher's QoS).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Service clients: Fast DDS hands every client every answer, so concurrent clients need a
# deeper history than the default 10 not to lose their own.
SERVICE_CLIENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                reliability=ReliabilityPolicy.RELIABLE)

# run_node(): the executor wakes at least this often to see a stop request [s].
SPIN_STEP_S = 0.1
# run_node(): how long a node may take, still spun, to end its work in progress on a stop [s].
FINISH_TIMEOUT_S = 5.0
FINISH_LINGER_S = 0.2         # and spins this long after it, for its last answers to leave [s]
# ARM_KINEMATICS_EXECUTOR=single puts every node on rclpy's SingleThreadedExecutor.
EXECUTOR_VARIABLE = 'ARM_KINEMATICS_EXECUTOR'
# Seconds between repeats of the same warning about bad input.
WARN_THROTTLE_S = 5.0

_ARM_PARAMETER_DESCRIPTIONS = {
    'joint_names': 'joint names in chain order (base yaw, shoulder, elbow, wrist pitch, roll)',
    'geometry.l0': 'base to shoulder axis along z [m]',
    'geometry.l1': 'upper arm, shoulder to elbow [m]',
    'geometry.l2': 'forearm, elbow to wrist pitch axis [m]',
    'geometry.l3': 'wrist pitch axis to tool point along the tool axis [m]',
    'geometry.d1': 'lateral offset at the elbow and again at the wrist [m]',
    'geometry.d2': 'tool point offset normal to the tool axis [m]',
    'joint_limits.lower': 'lower position limit per joint [rad]',
    'joint_limits.upper': 'upper position limit per joint [rad]',
    'joint_limits.velocity': 'speed limit per joint [rad/s]',
    'joint_limits.acceleration': 'acceleration limit per joint [rad/s^2]',
    'joint_limits.effort': 'torque limit per joint [N m]',
    'joint_limits.jerk': 'jerk limit per joint [rad/s^3]; unset: unlimited',
}


def declare_arm_parameters(node: Node) -> ArmConfig:
    """
    Declare the arm's read-only parameters (defaults: config/arm.yaml) and validate them.

    Raises ConfigError naming the bad parameter.
    """
    defaults = default_config().to_parameters()
    # An optional limit the packaged file leaves unset is declared by its type alone (a value
    # of None until a parameter file sets it): a default of [] would make it a byte array.
    defaults.update({f'joint_limits.{key}': Parameter.Type.DOUBLE_ARRAY
                     for key in OPTIONAL_PER_JOINT_KEYS if f'joint_limits.{key}' not in defaults})
    values = {}
    for name, default in defaults.items():
        descriptor = ParameterDescriptor(
            description=_ARM_PARAMETER_DESCRIPTIONS[name], read_only=True)
        values[name] = node.declare_parameter(name, default, descriptor).value
    return ArmConfig.from_parameters(values)


def declare_parameter(node: Node, name: str, default: Any, description: str,
                      read_only: bool = False,
                      limits: Optional[tuple[float, float]] = None) -> Any:
    """
    Declare one parameter with a descriptor; returns its value.

    ``limits`` (low, high), for a double or integer parameter, go into the descriptor as its
    FloatingPointRange / IntegerRange: ``ros2 param describe`` shows them, and rclpy refuses a
    value outside them (NaN included) at start-up and at run time alike.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if limits is not None:
        low, high = limits
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            raise TypeError(f'{name}: limits need a double or integer parameter')
        if isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high))]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high))]
    return node.declare_parameter(name, default, descriptor).value


def overridable(profile: QoSProfile) -> dict:
    """
    Keyword arguments giving a publisher or subscription ``profile``, overridable by users.

    Parameters ``qos_overrides./<topic>.<publisher|subscription>.<policy>`` change history,
    depth and reliability at start-up. rclpy writes the overrides into the profile object it
    is given, so each entity gets its own copy and the module's profiles stay as declared.
    """
    return {'qos_profile': copy.copy(profile),
            'qos_overriding_options': QoSOverridingOptions.with_default_policies()}


def steady_clock() -> Clock:
    """Return a monotonic clock, for timers that must run whatever ROS time does."""
    return Clock(clock_type=ClockType.STEADY_TIME)


PACKAGE_URL = 'package://'


def resolve_path(path: str) -> pathlib.Path:
    """
    Return the file a node is given: an absolute path, or ``package://<package>/<path>``.

    A node's working directory is wherever it was started (ros2 run, ros2 launch, a service
    call from elsewhere), so a relative path would name different files: ValueError says so.
    ValueError too for a package that is not installed.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

    if path.startswith(PACKAGE_URL):
        package, _, rest = path[len(PACKAGE_URL):].partition('/')
        try:
            return pathlib.Path(get_package_share_directory(package)) / rest
        except PackageNotFoundError:
            raise ValueError(f'{path}: package {package!r} is not installed') from None
    if not pathlib.Path(path).is_absolute():
        raise ValueError(f'{path}: give an absolute path or package://<package>/<path> (a '
                         "relative path would be read from the node's working directory)")
    return pathlib.Path(path)


def make_executor(events: bool) -> Executor:
    """
    Return rclpy's ``EventsExecutor`` if ``events``, else its ``SingleThreadedExecutor``.

    Nodes whose class sets ``EVENTS_EXECUTOR = True`` (fk_node, ik_node, mock_hardware:
    subscriptions, services, publishers, steady timers and ik_node's action client only) are
    spun by the EventsExecutor.
    It dispatches each message as it arrives in C++, where SingleThreadedExecutor rebuilds and
    scans a wait set of every entity in Python on each ``spin_once``: half the CPU per message
    here, and what kept fk_node from following 3 kHz. It is experimental in rclpy 7.1 (no guard
    conditions; sysid_node, with its action server and worker threads completing rclpy futures,
    is not proven on it and stays on SingleThreadedExecutor), and its ``spin()`` does not return
    on its own, so :func:`run_node` drives ``spin_once(timeout)`` for both.
    ``ARM_KINEMATICS_EXECUTOR=single`` puts every node on SingleThreadedExecutor.
    """
    choice = os.environ.get(EXECUTOR_VARIABLE, 'events')
    if choice not in ('events', 'single'):
        raise ConfigError(f'{EXECUTOR_VARIABLE}={choice!r}: use events (the default) or single')
    if events and choice == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(node_class: Callable[[], Node], args: Sequence[str] | None = None,
             events_executor: Optional[bool] = None) -> int:
    """
    Spin one node until SIGINT or SIGTERM, then tear it down; return the exit code.

    0 after a signal or an external shutdown; 1, with the reason on stderr and no traceback,
    when building the node raises ConfigError or ParameterException (e.g. a bad ``-p``).

    rclpy's own signal handlers are not installed. On a signal they shut the context down from
    a helper thread while the executor may be rebuilding its wait set (RCLError: the given
    context is not valid) or already back in a wait nothing wakes, and the chained Python
    handler raises KeyboardInterrupt wherever the main thread happens to be (inside message
    conversion, in a ``__del__`` that swallows it). Here the first signal only records a
    request (:mod:`~arm_kinematics.ros.stopping`, installed by the console script before the
    heavy imports, or here), the executor returns at least every SPIN_STEP_S to look at it, and
    this thread destroys the node and shuts the context down, in that order. From the first
    signal on, and from the start of the stop whatever started it, both signals are ignored
    (SIG_IGN) until the process has exited: any number more, a terminal's Ctrl-C and the
    launcher's, during the teardown or the interpreter's finalization, change nothing, and a
    signal before the node was built stops it before it starts.

    The executor is :func:`make_executor`'s, events-driven if ``events_executor`` (default:
    the class's ``EVENTS_EXECUTOR``, else false). A node with work in progress (an action's goal)
    ends it first, still spun, so that its client gets an answer: its ``finish_work()`` stops
    the work and returns whether it has ended, and the executor spins until then
    (FINISH_TIMEOUT_S at most).
    """
    stopping.install()
    if stopping.requested():
        return 0       # a signal while the modules loaded: nothing started, nothing to stop
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    executor = node = None
    try:
        if events_executor is None:
            events_executor = getattr(node_class, 'EVENTS_EXECUTOR', False)
        executor = make_executor(events_executor)
        node = node_class()
        executor.add_node(node)
        while not stopping.requested() and executor.context.ok():
            executor.spin_once(timeout_sec=SPIN_STEP_S)
    except ExternalShutdownException:
        pass   # the context was shut down elsewhere: a clean stop as well
    except (ConfigError, ParameterException) as error:   # e.g. -p publish_rate:=50 (an int)
        print(f'{getattr(node_class, "NODE_NAME", "node")}: configuration error: {error}',
              file=sys.stderr)
        return 1
    finally:
        stopping.ignore()
        if node is not None:
            finish_work(executor, node)
            executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return 0


def finish_work(executor, node: Node) -> None:
    """Spin while a node ends its work in progress, if it has a ``finish_work`` method."""
    finish = getattr(node, 'finish_work', None)
    if finish is None or not executor.context.ok():
        return
    finished = finish()
    if finished():
        return       # nothing was in progress, so no answer is on its way: no linger either
    deadline = time.monotonic() + FINISH_TIMEOUT_S
    while not finished() and time.monotonic() < deadline and executor.context.ok():
        executor.spin_once(timeout_sec=SPIN_STEP_S)
    # Then a little longer: the middleware sends the last answers from its own threads, and a
    # node destroyed at once loses them (its client would never see the goal's result).
    deadline = time.monotonic() + FINISH_LINGER_S
    while time.monotonic() < deadline and executor.context.ok():
        executor.spin_once(timeout_sec=max(0.0, deadline - time.monotonic()))
