"""
The mock arm's simulation core: joint dynamics, its controllers and sensor noise (numpy, no ROS).

Each joint follows the model of :mod:`arm_kinematics.dynamics.per_joint`::

    tau = I * qdd + B * qd + G(q) + Fc * sign(qd)

integrated at a fixed step ``dt = 1 / physics_rate`` by **semi-implicit (symplectic) Euler**::

    qd[n+1] = qd[n] + dt * qdd(q[n], qd[n], tau[n]);     q[n+1] = q[n] + dt * qd[n+1]

so one step's velocity change is exactly ``dt * (tau - B qd - G - Fc sign(qd)) / I`` and a
constant torque settles on exactly the continuous terminal velocity. Coulomb friction sticks: a
joint at rest stays there while ``|tau - G| <= Fc``, and a joint whose velocity would cross zero
within a step stops. Position limits stop the joint on the limit with its velocity zeroed; the
motor torque is saturated at the effort limit (the torque published is the one applied).

Controllers (the last command kind wins):

* position: a reference r moves to the target at up to the joint's speed limit, and a PD loop
  with gravity compensation pulls the joint after it, ``tau = Kp (r - q) - Kd qd + G(q)``, so
  ``I q'' + (B + Kd) q' + Kp q = Kp r``: ``Kp = I wn^2``, ``Kd = 2 I wn - B`` put a double pole
  at ``-wn`` (critically damped, :func:`critically_damped_gains`). Its impulse response is
  positive, so from rest and below the torque limits the joint neither overshoots the target
  nor outruns the reference's speed;
* trajectory: the same gains track a :class:`Trajectory` (cubic Hermite between points when
  velocities are given, else linear) with feed-forward,
  ``tau = Kp (q_ref - q) + Kd (qd_ref - qd) + B qd_ref + I qdd_ref + G(q)``, so that the
  tracking error obeys ``I e'' + (B + Kd) e' + Kp e = 0``;
* effort: the command is the motor torque (no compensation).

A new command continues from its own controller's reference when that kind is already active,
else from the arm's actual state.

The controllers see the true state; Gaussian noise is added only to the published samples, from
a generator seeded with ``seed``, so a run is a function of its seed and its commands.
Units: [rad], [rad/s], [rad/s^2], [N m], [s]; arrays (5,) in joint_names order.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math
from typing import Any, Deque, NamedTuple, Optional, Sequence

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.dynamics.per_joint import ArmDynamics, PARAMETER_NAMES
import numpy as np

PHYSICS_RATE_HZ = 1000.0
# Closed-loop natural frequency of the position/trajectory PD loop, every joint [rad/s]:
# settles a 1 rad step error to 1 mrad in about 9.2 / wn = 0.37 s.
NATURAL_FREQUENCY_RAD_S = 25.0
# Semi-implicit Euler is stable for wn * dt < 2; keep well inside (the step is 1 ms by default).
MAX_FREQUENCY_STEP = 0.5
# Fault-injection draws come from their own stream, so faults never shift the noise sequence.
FAULT_STREAM = 1


class ControlMode(enum.Enum):
    """The controller in charge: the kind of the last command accepted."""

    POSITION = 'position'
    TRAJECTORY = 'trajectory'
    EFFORT = 'effort'


class CommandError(ValueError):
    """A command is refused: ``kind`` names the problem's class (for throttling), str() says it."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class Noise(NamedTuple):
    """Standard deviations of the Gaussian noise on published samples."""

    position: float = 0.0   # [rad]
    velocity: float = 0.0   # [rad/s]
    effort: float = 0.0     # [N m]


class Sample(NamedTuple):
    """One published joint state: sample time [s], and (5,) position, velocity, effort."""

    time: float
    position: np.ndarray    # [rad]
    velocity: np.ndarray    # [rad/s]
    effort: np.ndarray      # [N m], the torque applied (after saturation)


def critically_damped_gains(dynamics: ArmDynamics,
                            natural_frequency: float = NATURAL_FREQUENCY_RAD_S
                            ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the PD gains (Kp [N m/rad], Kd [N m s/rad]), shape (5,), for a double pole at -wn.

    ``Kp = I wn^2``, ``Kd = 2 I wn - B`` (the joint's own damping B supplies the rest). Raises
    ValueError when wn is so low that a joint's damping alone exceeds critical (Kd < 0).
    """
    inertia, damping = np.asarray(dynamics.inertia), np.asarray(dynamics.damping)
    kp = inertia * natural_frequency ** 2
    kd = 2.0 * inertia * natural_frequency - damping
    if not natural_frequency > 0.0 or np.any(kd < 0.0):
        raise ValueError(f'natural frequency {natural_frequency} rad/s is too low for damping '
                         f'{dynamics.damping}: needs wn >= B / (2 I) > 0')
    return kp, kd


def format_ground_truth(dynamics: ArmDynamics, arm: ArmConfig,
                        natural_frequency: float = NATURAL_FREQUENCY_RAD_S) -> str:
    """Return a text table of the true dynamics and the PD gains, one row per joint."""
    kp, kd = critically_damped_gains(dynamics, natural_frequency)
    columns = [getattr(dynamics, name) for name in PARAMETER_NAMES] + [kp, kd]
    header = ('joint', 'I [kg m2]', 'B [N m s]', 'gc [N m]', 'gs [N m]', 'Fc [N m]',
              'Kp [N m/rad]', 'Kd [N m s]')
    lines = [f'{header[0]:<14}' + ''.join(f'{h:>14}' for h in header[1:])]
    for index, name in enumerate(arm.joint_names):
        lines.append(f'{name:<14}' + ''.join(f'{c[index]:>14.6g}' for c in columns))
    lines.append(f'PD natural frequency {natural_frequency:g} rad/s (critically damped); '
                 'B: viscous friction [N m s/rad]')
    return '\n'.join(lines)


class Trajectory:
    """
    A joint trajectory through knots at absolute times [s], sampled as (q, qd, qdd) (5,) each.

    times (K,) strictly increasing, positions (K, 5) [rad], velocities (K, 5) [rad/s] or None.
    With velocities each segment is a cubic Hermite spline; without, positions are linear in
    time. Before the first knot the first position is held, after the last knot the last one.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray,
                 velocities: Optional[np.ndarray]) -> None:
        self.times, self.positions, self.velocities = times, positions, velocities

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the reference position [rad], velocity [rad/s], acceleration [rad/s^2] at t."""
        times, positions = self.times, self.positions
        zero = np.zeros(positions.shape[1])
        if t <= times[0]:
            return positions[0], zero, zero
        if t >= times[-1]:
            return positions[-1], zero, zero
        i = int(np.searchsorted(times, t, side='right')) - 1
        h = times[i + 1] - times[i]
        s = (t - times[i]) / h
        p0, p1 = positions[i], positions[i + 1]
        if self.velocities is None:
            return p0 + s * (p1 - p0), (p1 - p0) / h, zero
        m0, m1 = self.velocities[i] * h, self.velocities[i + 1] * h
        s2, s3 = s * s, s * s * s
        q = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (3 * s2 - 2 * s3) * p1
             + (s3 - s2) * m1)
        dq = (6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (6 * s - 6 * s2) * p1 + (
            3 * s2 - 2 * s) * m1
        ddq = (12 * s - 6) * p0 + (6 * s - 4) * m0 + (6 - 12 * s) * p1 + (6 * s - 2) * m1
        return q, dq / h, ddq / (h * h)


class ArmSimulation:
    """
    The simulated arm: state, controllers, fixed-step physics and noisy samples.

    Starts at rest at ``initial_positions`` [rad] (default zeros), holding them under position
    control. ``time`` is the simulated time [s] since the start, ``steps`` the physics steps taken.
    """

    def __init__(self, arm: ArmConfig, dynamics: ArmDynamics,
                 physics_rate: float = PHYSICS_RATE_HZ,
                 initial_positions: Optional[Sequence[float]] = None,
                 noise: Noise = Noise(), seed: int = 0,
                 natural_frequency: float = NATURAL_FREQUENCY_RAD_S) -> None:
        if not (math.isfinite(physics_rate) and physics_rate > 0.0):
            raise ValueError(f'physics_rate must be a finite rate > 0 Hz, got {physics_rate}')
        self.arm, self.dynamics = arm, dynamics
        self.physics_rate, self.dt = float(physics_rate), 1.0 / physics_rate
        if natural_frequency * self.dt > MAX_FREQUENCY_STEP:
            raise ValueError(f'natural frequency {natural_frequency} rad/s is too high for '
                             f'{physics_rate} Hz physics (wn * dt must be <= '
                             f'{MAX_FREQUENCY_STEP})')
        self.kp, self.kd = critically_damped_gains(dynamics, natural_frequency)
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self._lower, self._upper = np.array(arm.lower), np.array(arm.upper)
        self._effort_limit, self._speed_limit = np.array(arm.effort), np.array(arm.velocity)
        self._max_move = self._speed_limit * self.dt    # reference step at the speed limit [rad]
        self._inertia, self._damping = np.array(dynamics.inertia), np.array(dynamics.damping)
        self._gc, self._gs = np.array(dynamics.gravity_cos), np.array(dynamics.gravity_sin)
        self._coulomb = np.array(dynamics.coulomb)
        self._sticky = self._coulomb > 0.0
        self._any_sticky = bool(self._sticky.any())
        q0 = np.zeros(len(arm.joint_names)) if initial_positions is None else (
            self.check_positions(initial_positions, 'initial positions'))
        self.steps = 0
        self.q, self.qd, self.effort = q0.copy(), np.zeros_like(q0), np.zeros_like(q0)
        self.mode = ControlMode.POSITION
        self.target = q0.copy()                       # position command [rad]
        self.q_ref, self.qd_ref = q0.copy(), np.zeros_like(q0)
        self.effort_command = np.zeros_like(q0)       # [N m]
        self.trajectory: Optional[Trajectory] = None
        self.effort = self._saturate(self._control())

    @property
    def time(self) -> float:
        """Return the simulated time [s]."""
        return self.steps * self.dt

    # --- commands (each validates fully before it changes anything) ----------------------------

    def check_positions(self, values: Sequence[float], what: str) -> np.ndarray:
        """Return values as (5,) [rad]; CommandError if the length, finiteness or limits fail."""
        q = self._vector(values, what)
        outside = [f'{n} {v:.6g}' for n, v, lo, hi in zip(
            self.arm.joint_names, q, self._lower, self._upper) if not lo <= v <= hi]
        if outside:
            raise CommandError('limits', f'{what}: {", ".join(outside)} outside the position '
                               'limits [rad]')
        return q

    def command_positions(self, values: Sequence[float]) -> None:
        """Track these joint positions [rad] (joint order) with the PD loop."""
        target = self.check_positions(values, 'position command')
        self._take_reference(ControlMode.POSITION)
        self.mode, self.target = ControlMode.POSITION, target

    def command_efforts(self, values: Sequence[float]) -> None:
        """Apply these motor torques [N m] (joint order) until the next command."""
        tau = self._vector(values, 'effort command')
        over = [f'{n} {v:.6g}' for n, v, limit in zip(
            self.arm.joint_names, tau, self._effort_limit) if abs(v) > limit]
        if over:
            raise CommandError('limits', f'effort command: {", ".join(over)} beyond the effort '
                               'limits [N m]')
        self.mode, self.effort_command = ControlMode.EFFORT, tau

    def command_trajectory(self, joint_names: Sequence[str], times_from_start: Sequence[float],
                           positions: Sequence[Sequence[float]],
                           velocities: Sequence[Sequence[float]],
                           start_time: Optional[float] = None) -> Trajectory:
        """
        Follow a trajectory; joints by name (every arm joint once, any order).

        times_from_start (K,) [s] after ``start_time`` [s] (None: now); positions (K, J) [rad];
        velocities (K, J) [rad/s] or K empty rows (then linear). The path starts from the
        current reference at the current time. Returns the trajectory followed.
        """
        order = self._joint_order(joint_names)
        start = self.time if start_time is None else float(start_time)
        times = self._vector(times_from_start, 'trajectory time_from_start', len(positions))
        if len(times) == 0 or not math.isfinite(start):
            raise CommandError('empty', 'trajectory: no points' if len(times) == 0
                               else f'trajectory: start time {start} is not finite')
        if times[0] < 0.0 or np.any(np.diff(times) <= 0.0):
            raise CommandError('time', 'trajectory: time_from_start must be >= 0 and strictly '
                               f'increasing, got {times.tolist()}')
        knots = np.array([self.check_positions(self._vector(p, f'trajectory point {k} '
                                                            'positions', len(order))[order],
                                               f'trajectory point {k}')
                          for k, p in enumerate(positions)])
        slopes = self._trajectory_velocities(velocities, order)
        times = start + times
        if times[-1] <= self.time:
            raise CommandError('time', f'trajectory ends at {times[-1]:.6g} s, before now '
                               f'({self.time:.6g} s)')
        self._take_reference(ControlMode.TRAJECTORY)
        if times[0] > self.time:      # from where the reference is now to the first point
            times = np.concatenate(([self.time], times))
            knots = np.vstack((self.q_ref, knots))
            slopes = None if slopes is None else np.vstack((self.qd_ref, slopes))
        self.mode, self.trajectory = ControlMode.TRAJECTORY, Trajectory(times, knots, slopes)
        return self.trajectory

    def _trajectory_velocities(self, velocities: Sequence[Sequence[float]],
                               order: list[int]) -> Optional[np.ndarray]:
        if all(len(v) == 0 for v in velocities):
            return None
        rows = []
        for k, row in enumerate(velocities):
            v = self._vector(row, f'trajectory point {k} velocities', len(order))[order]
            fast = [f'{n} {x:.6g}' for n, x, limit in zip(
                self.arm.joint_names, v, self._speed_limit) if abs(x) > limit]
            if fast:
                raise CommandError('limits', f'trajectory point {k} velocities: '
                                   f'{", ".join(fast)} beyond the speed limits [rad/s]')
            rows.append(v)
        return np.array(rows)

    def _joint_order(self, joint_names: Sequence[str]) -> list[int]:
        """Return, per arm joint, its index in joint_names; CommandError naming a bad name."""
        names = list(joint_names)
        unknown = [n for n in names if n not in self.arm.joint_names]
        if unknown:
            raise CommandError('joint names', f'trajectory: unknown joint(s) {", ".join(unknown)}')
        missing = [n for n in self.arm.joint_names if n not in names]
        if missing or len(set(names)) != len(names):
            raise CommandError('joint names', 'trajectory: needs every joint once, '
                               f'got {", ".join(names) or "no names"}')
        return [names.index(n) for n in self.arm.joint_names]

    def _vector(self, values: Sequence[float], what: str,
                length: Optional[int] = None) -> np.ndarray:
        length = len(self.arm.joint_names) if length is None else length
        try:
            vector = np.array(values, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise CommandError('type', f'{what}: not a list of numbers') from None
        if len(vector) != length:
            raise CommandError('length', f'{what}: {len(vector)} values, expected {length}')
        if not np.all(np.isfinite(vector)):
            raise CommandError('not finite', f'{what}: {vector.tolist()} is not finite')
        return vector

    def set_state(self, positions: Sequence[float],
                  velocities: Optional[Sequence[float]] = None) -> None:
        """Place the arm at positions [rad] moving at velocities [rad/s] (default: at rest)."""
        q = self.check_positions(positions, 'state positions')
        qd = (np.zeros_like(q) if velocities is None
              else self._vector(velocities, 'state velocities'))
        self.q, self.qd = q, qd
        self.mode, self.target = ControlMode.POSITION, q.copy()
        self.q_ref, self.qd_ref = q.copy(), qd.copy()

    def _take_reference(self, mode: ControlMode) -> None:
        """Start a command of ``mode`` from its reference if it is active, else from the state."""
        if self.mode is not mode:
            self.q_ref, self.qd_ref = self.q.copy(), self.qd.copy()

    # --- physics -------------------------------------------------------------------------------

    def step(self, count: int = 1) -> None:
        """Advance the simulation by ``count`` physics steps of dt."""
        dt, lower, upper = self.dt, self._lower, self._upper
        for _ in range(count):
            tau = self._saturate(self._control())
            qd_next = self.qd + dt * self.acceleration(self.q, self.qd, tau)
            if self._any_sticky:
                qd_next[self._sticky & (qd_next * self.qd < 0.0)] = 0.0
            q_next = self.q + dt * qd_next
            stopped = (q_next < lower) | (q_next > upper)
            if stopped.any():
                q_next = np.clip(q_next, lower, upper)
                qd_next[stopped] = 0.0
            self.q, self.qd, self.effort = q_next, qd_next, tau
            self.steps += 1

    def run_for(self, seconds: float) -> None:
        """Advance by the whole number of steps nearest to ``seconds`` [s]."""
        self.step(int(round(seconds * self.physics_rate)))

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return qdd [rad/s^2] under motor torque tau [N m], with sticking Coulomb friction."""
        net = tau - self._damping * qd - self._gc * np.cos(q) - self._gs * np.sin(q)
        if self._any_sticky:
            at_rest = qd == 0.0
            coulomb = np.where(at_rest, np.clip(net, -self._coulomb, self._coulomb),
                               self._coulomb * np.sign(qd))
            net = net - coulomb
        return net / self._inertia

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return the holding torque G(q) [N m]."""
        return self._gc * np.cos(q) + self._gs * np.sin(q)

    def _control(self) -> np.ndarray:
        """Return the commanded motor torque [N m] for this step, advancing the reference."""
        if self.mode is ControlMode.EFFORT:
            return self.effort_command
        if self.mode is ControlMode.POSITION:
            move = np.minimum(np.maximum(self.target - self.q_ref, -self._max_move),
                              self._max_move)
            self.q_ref = self.q_ref + move
            return self.kp * (self.q_ref - self.q) - self.kd * self.qd + self.gravity(self.q)
        self.q_ref, self.qd_ref, qdd_ref = self.trajectory.sample(self.time)
        return (self.kp * (self.q_ref - self.q) + self.kd * (self.qd_ref - self.qd)
                + self._damping * self.qd_ref + self._inertia * qdd_ref + self.gravity(self.q))

    def _saturate(self, tau: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(tau, -self._effort_limit), self._effort_limit)

    # --- sensing -------------------------------------------------------------------------------

    def sample(self) -> Sample:
        """Return the current state with the configured noise (the generator advances)."""
        noise = self._rng.standard_normal((3, len(self.q)))
        return Sample(self.time, self.q + self.noise.position * noise[0],
                      self.qd + self.noise.velocity * noise[1],
                      self.effort + self.noise.effort * noise[2])


@dataclasses.dataclass
class PublishFaults:
    """
    Fault injection on published samples: drops, freezes and latency (all off by default).

    Each offered item is dropped with probability ``drop_fraction`` (a seeded draw per item, made
    even when off, so the sequence repeats), dropped while ``frozen`` or before
    ``frozen_until`` [s], else released ``latency`` [s] after its time.
    """

    seed: int = 0
    drop_fraction: float = 0.0
    latency: float = 0.0            # [s]
    frozen: bool = False
    frozen_until: float = -math.inf  # [s]
    dropped: int = 0
    _pending: Deque[tuple[float, Any]] = dataclasses.field(default_factory=collections.deque)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng([self.seed, FAULT_STREAM])

    def freeze_for(self, now: float, duration: float) -> None:
        """Drop every item from ``now`` [s] for ``duration`` [s]."""
        self.frozen_until = now + duration

    def offer(self, time: float, item: Any) -> None:
        """Queue an item of time ``time`` [s] for release, unless a fault drops it."""
        draw = self._rng.random()
        if self.frozen or time < self.frozen_until or draw < self.drop_fraction:
            self.dropped += 1
            return
        self._pending.append((time + self.latency, item))

    def release(self, now: float) -> list[Any]:
        """Return, oldest first, the queued items due at ``now`` [s]."""
        due = []
        while self._pending and self._pending[0][0] <= now:
            due.append(self._pending.popleft()[1])
        return due
