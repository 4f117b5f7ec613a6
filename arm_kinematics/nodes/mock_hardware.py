"""
mock_hardware: the simulated arm, speaking ros2_control's topics (glue around the simulation).

Publishes ``joint_states`` (sensor_msgs/JointState: name, position [rad], velocity [rad/s],
effort = the motor torque applied [N m]) every ``1/publish_rate`` of simulated time, stamped with
the sample's time; best effort (JOINT_STATE_QOS), or reliable like ros2_control's broadcaster
with ``qos_overrides./joint_states.publisher.reliability:=reliable``. Subscribes
``forward_position_controller/commands`` and ``forward_effort_controller/commands``
(std_msgs/Float64MultiArray, joint order) and
``joint_trajectory_controller/joint_trajectory`` (trajectory_msgs/JointTrajectory, joints by
name, timed from header.stamp, or from now when it is zero; with velocities a cubic Hermite
spline, with accelerations too a quintic one). The last command kind accepted wins.
A command of the wrong length, with NaN/inf, outside the limits or naming an unknown joint is
refused with a warning naming the problem (throttled per topic and kind); the state is
unaffected.

Time. By default the simulation runs in real time: a wall timer ticks every ``1/publish_rate``
and each tick integrates, in physics steps, the ROS time elapsed since the last one, publishing
the samples that fell due; stamps are ROS (system) time. With ``use_sim_time`` the node owns the
time: stamps are simulated time from 0 and each sample also goes out on ``/clock``. A wall timer
then ticks TICKS_PER_SAMPLE times per sample at the requested pace (period: sample period /
real_time_factor / 2; 0, always ready, for a factor of 0 or inf: as fast as possible) and each
tick integrates ``real_time_factor`` times the wall time since the last one, but never past the
next sample. So a tick publishes at most one sample and returns, and commands arriving meanwhile
are taken between ticks at any factor; when the node cannot keep up, simulated time runs slower
than asked (no catch-up bursts).
The true dynamics are read-only parameters ``dynamics.*`` (defaults: config/mock_hardware.yaml):
``dynamics.model`` picks the plant (:data:`~arm_kinematics.dynamics.plants.PLANTS`, spelled
``rigid-body`` or ``rigid_body``), ``rigid-body`` (``dynamics.inertial.*`` and
``dynamics.joint_dynamics.*``) or doc/derivation.md's ``per-joint`` model (``dynamics.inertia``,
``damping``, ``gravity_cos``, ``gravity_sin``, ``coulomb``); every plant's truth is declared.
``effort_joints`` names the joints that ``forward_effort_controller/commands`` drives
(ros2_control: that controller's ``joints``); the others keep their last command, so a joint
can move under effort while the rest are held.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from arm_kinematics.core.config import ConfigError
from arm_kinematics.core.names import (
    CLOCK_TOPIC, EFFORT_COMMAND_TOPIC, JOINT_STATES_TOPIC, MOCK_HARDWARE_NODE, NS_PER_S,
    POSITION_COMMAND_TOPIC, stamp_ns, stamp_seconds, TRAJECTORY_TOPIC)
from arm_kinematics.dynamics.faults import PublishFaults
from arm_kinematics.dynamics.plants import MODEL_PARAMETER, PLANTS
from arm_kinematics.dynamics.simulation import (
    ArmSimulation, CommandError, load_plant_model, Noise, PHYSICS_RATE_HZ, Sample)
from arm_kinematics.ros.common import (
    COMMAND_QOS, declare_arm_parameters, declare_parameter, JOINT_STATE_QOS, overridable,
    run_node, steady_clock, WARN_THROTTLE_S)
from builtin_interfaces.msg import Time
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

# As rclcpp::ClockQoS (and rclpy's time source subscription): best effort, the last one.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

PUBLISH_RATE_HZ = 100.0
MIN_TICK_S = 0.001        # real time: shortest wall timer period [s]
TICKS_PER_SAMPLE = 2      # sim time: wall ticks per sample period at the requested factor
MAX_LAG_S = 0.5           # real time: further behind than this, the simulation skips ahead [s]
LATE_JUMP_RAD = 1e-3      # a trajectory joined in progress: a reference jump worth a warning

# name: (default, description, read_only)
PARAMETERS = {
    'physics_rate': (PHYSICS_RATE_HZ, 'physics steps per second of simulated time [Hz]', True),
    'publish_rate': (PUBLISH_RATE_HZ, f'{JOINT_STATES_TOPIC} per second of simulated time [Hz]; a '
                     'whole number of physics steps apart', True),
    'seed': (0, 'seed of the noise and fault generators', True),
    'initial_positions': ([0.0] * 5, 'joint positions at start, held under position control '
                          '[rad]', True),
    'real_time_factor': (1.0, 'with use_sim_time: simulated seconds per wall second (0 or inf: '
                         'as fast as possible); ignored in real time', False),
    'noise_position': (0.0, 'std dev of the Gaussian noise on published positions [rad]', False),
    'noise_velocity': (0.0, 'std dev of the noise on published velocities [rad/s]', False),
    'noise_effort': (0.0, 'std dev of the noise on published efforts [N m]', False),
    'fault_drop_fraction': (0.0, f'fault: share of {JOINT_STATES_TOPIC} dropped at random, 0..1',
                            False),
    'fault_freeze': (False, f'fault: publish no {JOINT_STATES_TOPIC} while true', False),
    'fault_freeze_duration': (0.0, f'fault: setting it > 0 stops {JOINT_STATES_TOPIC} for that '
                              'long from now [s]', False),
    'fault_latency': (0.0, 'fault: publish each joint_state this long after its stamp [s] '
                      '(rounded up to a tick)', False),
    'effort_joints': (['all'], f'joints {EFFORT_COMMAND_TOPIC} drives, its values in '
                      'this order ([all]: every joint, joint order); the others keep their '
                      'command (held)', False),
}
# Finite ranges of the scalar parameters (descriptors: rclpy enforces them, `ros2 param
# describe` shows them); check_parameters adds the rest (real_time_factor may be inf).
LIMITS = {
    'physics_rate': (1.0, 1e5), 'publish_rate': (1e-3, 1e5), 'seed': (0, 2 ** 31 - 1),
    'noise_position': (0.0, 10.0), 'noise_velocity': (0.0, 100.0), 'noise_effort': (0.0, 100.0),
    'fault_drop_fraction': (0.0, 1.0), 'fault_freeze_duration': (0.0, 3600.0),
    'fault_latency': (0.0, 60.0),
}
NON_NEGATIVE = ('noise_position', 'noise_velocity', 'noise_effort', 'fault_freeze_duration',
                'fault_latency')
MODEL_DESCRIPTION = 'the plant: ' + ' or '.join(PLANTS.names)


class MockHardware(Node):
    """The simulated arm: commands in, joint states (and, in sim time, /clock) out."""

    NODE_NAME = MOCK_HARDWARE_NODE
    # Spun by rclpy's EventsExecutor (ros.common.make_executor): no guard conditions here.
    EVENTS_EXECUTOR = True

    def __init__(self, **node_options) -> None:
        super().__init__(self.NODE_NAME, **node_options)
        self.arm = declare_arm_parameters(self)
        self.model, self.truths = self.declare_truth()
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        # Checked before declaring: start-up values (-p, --params-file) pass the same checks as
        # run-time ones (a refused one ends the node with exit 1, naming it).
        self.add_on_set_parameters_callback(self.check_parameters)
        p = {name: declare_parameter(self, name, default, text, read_only, LIMITS.get(name))
             for name, (default, text, read_only) in PARAMETERS.items()}
        self.sim = self.make_simulation(p)
        self.faults = PublishFaults(seed=p['seed'])
        self.steps_per_sample = max(1, round(p['physics_rate'] / p['publish_rate']))
        self.timer = None
        self.effort_joints = None
        self.apply_parameters([Parameter(name, value=p[name]) for name, (_, _, read_only)
                               in PARAMETERS.items() if not read_only])
        self.origin_ns = 0 if self.sim_time else self.get_clock().now().nanoseconds
        self.names = list(self.arm.joint_names)
        self.warned: dict[tuple[str, str], float] = {}
        self.step_credit, self.last_wall = 0.0, time.monotonic()

        self.state_publisher = self.create_publisher(
            JointState, JOINT_STATES_TOPIC, **overridable(JOINT_STATE_QOS))
        self.clock_publisher = (self.create_publisher(ClockMessage, CLOCK_TOPIC, CLOCK_QOS)
                                if self.sim_time else None)
        self.create_subscription(Float64MultiArray, POSITION_COMMAND_TOPIC,
                                 self.on_position_command, COMMAND_QOS)
        self.create_subscription(Float64MultiArray, EFFORT_COMMAND_TOPIC,
                                 self.on_effort_command, COMMAND_QOS)
        self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, self.on_trajectory,
                                 COMMAND_QOS)
        self.add_post_set_parameters_callback(self.apply_parameters)
        self.timer = self.create_timer(self.tick_period(), self.on_tick, clock=steady_clock())
        self.get_logger().info(
            f'{p["physics_rate"]:g} Hz physics, {JOINT_STATES_TOPIC} at '
            f'{p["physics_rate"] / self.steps_per_sample:g} Hz, '
            + (f'sim time x {p["real_time_factor"]:g} ({CLOCK_TOPIC})' if self.sim_time
               else 'real time'))

    def declare_truth(self) -> tuple[str, dict[str, Any]]:
        """
        Declare the true dynamics as read-only parameters (defaults from the packaged file).

        Returns the plant model (as PLANTS spells it) and every plant's truth, by its keyword
        (``dynamics``, ``inertials``); ConfigError names a bad one.
        """
        model = PLANTS.get(declare_parameter(self, MODEL_PARAMETER, load_plant_model(),
                                             MODEL_DESCRIPTION, read_only=True)).name
        truths = {}
        for kind in PLANTS:
            values = {name: declare_parameter(self, name, default, text, read_only=True)
                      for name, (default, text) in kind.parameters().items()}
            truths[kind.truth] = kind.from_parameters(values, self.arm)
        return model, truths

    def make_simulation(self, p: dict[str, Any]) -> ArmSimulation:
        """Build the simulation from the start-up parameters; ConfigError names a bad one."""
        if not 0.0 < p['publish_rate'] <= p['physics_rate']:
            raise ConfigError(f'publish_rate must be > 0 and <= physics_rate '
                              f'({p["physics_rate"]} Hz), got {p["publish_rate"]}')
        try:
            return ArmSimulation(self.arm, physics_rate=p['physics_rate'],
                                 initial_positions=p['initial_positions'], noise=Noise(),
                                 seed=p['seed'], model=self.model, **self.truths)
        except ValueError as error:     # CommandError included: initial positions
            raise ConfigError(str(error)) from None

    # --- parameters ----------------------------------------------------------------------------

    def check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse negative noise or durations, a drop fraction outside 0..1, a NaN rate."""
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name in NON_NEGATIVE and not (math.isfinite(value) and value >= 0.0):
                return SetParametersResult(successful=False,
                                           reason=f'{name} must be finite and >= 0')
            if name == 'fault_drop_fraction' and not 0.0 <= value <= 1.0:
                return SetParametersResult(successful=False, reason=f'{name} must be in 0..1')
            if name == 'real_time_factor' and not value >= 0.0:
                return SetParametersResult(successful=False,
                                           reason=f'{name} must be >= 0 (0 or inf: fastest)')
            if name == 'effort_joints' and (value != ['all'] and (
                    not value or len(set(value)) != len(value)
                    or not set(value) <= set(self.arm.joint_names))):
                return SetParametersResult(
                    successful=False, reason=f'{name} must be [all] or joints of '
                    f'{list(self.arm.joint_names)}, each once, got {list(value)}')
            if name == 'use_sim_time' and bool(value) != self.sim_time:
                return SetParametersResult(successful=False,
                                           reason='use_sim_time is read at start-up only')
        return SetParametersResult(successful=True)

    def apply_parameters(self, parameters: list[Parameter]) -> None:
        """Take the new noise, time factor and fault settings."""
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name.startswith('noise_'):
                self.sim.noise = self.sim.noise._replace(**{name[len('noise_'):]: value})
            elif name == 'real_time_factor':
                self.real_time_factor = value
                if self.timer is not None:
                    self.timer.timer_period_ns = round(self.tick_period() * NS_PER_S)
            elif name == 'fault_drop_fraction':
                self.faults.drop_fraction = value
            elif name == 'fault_freeze':
                self.faults.frozen = value
            elif name == 'fault_freeze_duration' and value > 0.0:
                self.faults.freeze_for(self.sim.time, value)
            elif name == 'fault_latency':
                self.faults.latency = value
            elif name == 'effort_joints':
                self.effort_joints = None if list(value) == ['all'] else list(value)

    # --- commands ------------------------------------------------------------------------------

    def on_position_command(self, message: Float64MultiArray) -> None:
        """Track the commanded joint positions [rad]."""
        self.command(POSITION_COMMAND_TOPIC, self.sim.command_positions, message.data)

    def on_effort_command(self, message: Float64MultiArray) -> None:
        """Apply the commanded joint torques [N m]."""
        self.command(EFFORT_COMMAND_TOPIC, self.sim.command_efforts, message.data,
                     self.effort_joints)

    def on_trajectory(self, message: JointTrajectory) -> None:
        """Follow a joint trajectory, timed from header.stamp (zero: now)."""
        start_ns = stamp_ns(message.header.stamp)
        start = None if start_ns == 0 else (start_ns - self.origin_ns) / NS_PER_S
        points = message.points
        times = [stamp_seconds(p.time_from_start) for p in points]
        reference = self.sim.q_ref.copy()
        taken = self.command(TRAJECTORY_TOPIC, self.sim.command_trajectory, message.joint_names,
                             times, [p.positions for p in points], [p.velocities for p in points],
                             start, [p.accelerations for p in points])
        late = self.sim.time - (start + times[0]) if taken and start is not None else 0.0
        if late > 0.0:      # joined in progress: from where it is now, not from the reference
            jump = float(np.max(np.abs(self.sim.trajectory.sample(self.sim.time)[0] - reference)))
            if jump > LATE_JUMP_RAD:
                self.warn(TRAJECTORY_TOPIC, 'late', f'{TRAJECTORY_TOPIC}: the trajectory arrived '
                          f'{late:.3g} s after its first point (sim time): joined in progress, '
                          f'the reference jumps {jump:.3g} rad')

    def command(self, topic: str, apply, *args: Any) -> bool:
        """Return True after applying a command, False after refusing it with a warning."""
        try:
            apply(*args)
        except CommandError as error:
            self.warn(topic, error.kind, f'{topic}: command refused: {error}')
            return False
        return True

    def warn(self, topic: str, kind: str, text: str) -> None:
        """Log a warning, at most once per WARN_THROTTLE_S per topic and kind of problem."""
        now, key = time.monotonic(), (topic, kind)
        if now - self.warned.get(key, -math.inf) >= WARN_THROTTLE_S:
            self.warned[key] = now
            self.get_logger().warning(text)

    # --- stepping and publishing ---------------------------------------------------------------

    def on_tick(self) -> None:
        """Step the physics to now (real time) or by the time factor (sim time), publishing."""
        wall = time.monotonic()
        # run_node shuts the context down only after the executor stopped: a tick never
        # publishes on a shut-down context.
        if self.sim_time:
            self.tick_sim_time(wall)
        else:
            self.tick_real_time()
        self.last_wall = wall

    def tick_period(self) -> float:
        """Return the wall timer's period [s] (0: always ready)."""
        sample_period = self.steps_per_sample * self.sim.dt
        if not self.sim_time:
            return max(MIN_TICK_S, sample_period)
        factor = self.real_time_factor
        if factor == 0.0 or math.isinf(factor):
            return 0.0
        return sample_period / factor / TICKS_PER_SAMPLE

    def tick_real_time(self) -> None:
        """Integrate up to the ROS time now, skipping ahead if far behind (a stalled process)."""
        now_ns = self.get_clock().now().nanoseconds
        due = math.floor((now_ns - self.origin_ns) / NS_PER_S * self.sim.physics_rate)
        lag = due - self.sim.steps
        if lag > MAX_LAG_S * self.sim.physics_rate:
            self.get_logger().warning(f'{lag * self.sim.dt:.3f} s behind real time: skipped',
                                      throttle_duration_sec=WARN_THROTTLE_S)
            self.origin_ns += round(lag * self.sim.dt * NS_PER_S)
            lag = 0
        self.advance(lag)
        self.publish_due((now_ns - self.origin_ns) / NS_PER_S)

    def tick_sim_time(self, wall: float) -> None:
        """Advance real_time_factor x the wall time since the last tick, up to the next sample."""
        to_sample = self.steps_per_sample - self.sim.steps % self.steps_per_sample
        factor = self.real_time_factor
        if factor == 0.0 or math.isinf(factor):
            self.advance(to_sample)
        else:
            credit = self.step_credit + factor * (wall - self.last_wall) * self.sim.physics_rate
            steps = min(int(credit), to_sample)
            self.step_credit = min(credit - steps, self.steps_per_sample)   # no debt piles up
            self.advance(steps)
        self.publish_due(self.sim.time)

    def advance(self, steps: int) -> None:
        """Take ``steps`` physics steps, publishing each sample that falls due on the way."""
        while steps > 0 and self.context.ok():
            count = min(steps, self.steps_per_sample - self.sim.steps % self.steps_per_sample)
            self.sim.step(count)
            steps -= count
            if self.sim.steps % self.steps_per_sample == 0:
                self.on_sample()

    def on_sample(self) -> None:
        """Publish /clock (sim time) and offer the noisy joint state to the fault injection."""
        stamp = self.stamp(self.sim.steps)
        if self.clock_publisher is not None:
            self.clock_publisher.publish(ClockMessage(clock=stamp))
        self.faults.offer(self.sim.time, self.joint_state(self.sim.sample(), stamp))
        self.publish_due(self.sim.time)

    def publish_due(self, now: float) -> None:
        """Publish the joint states that the injected latency lets out by ``now`` [s]."""
        for message in self.faults.release(now):
            self.state_publisher.publish(message)

    def stamp(self, steps: int) -> Time:
        """Return the ROS time of the simulation after ``steps`` physics steps."""
        ns = self.origin_ns + round(steps * NS_PER_S / self.sim.physics_rate)
        return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)

    def joint_state(self, sample: Sample, stamp: Time) -> JointState:
        """Build the JointState message of one sample."""
        message = JointState(name=self.names, position=sample.position.tolist(),
                             velocity=sample.velocity.tolist(), effort=sample.effort.tolist())
        message.header.stamp = stamp
        return message


def main(args=None) -> int:
    """Entry point of ``mock_hardware``."""
    return run_node(MockHardware, args)


if __name__ == '__main__':
    sys.exit(main())
