"""
The mock arm's simulation core: the plant, its controllers and sensor noise (numpy, no ROS).

Its text report is :mod:`~arm_kinematics.dynamics.report`'s, the faults injected into what the
mock publishes :mod:`~arm_kinematics.dynamics.faults`'.

The plant (``model``, one of :data:`~arm_kinematics.dynamics.plants.PLANTS`, either spelling):

* ``rigid-body`` (default): the arm as linked rigid bodies on Pinocchio
  (:class:`~arm_kinematics.dynamics.rigid_body.RigidBodyArm`), from its inertials
  (:class:`~arm_kinematics.core.inertials.ArmInertials`)::

      (M(q) + armature) qdd + C(q, qd) qd + g(q) + B qd + Fc sign(qd) = tau

* ``per-joint``: doc/derivation.md's model, each joint alone
  (:class:`~arm_kinematics.dynamics.per_joint.PerJointArm`, from
  :class:`~arm_kinematics.dynamics.per_joint.ArmDynamics`)::

      I qdd + B qd + G(q) + Fc sign(qd) = tau

Both answer the same calls (:class:`~arm_kinematics.dynamics.plants.Plant`: gravity, mass
matrix, inverse and forward dynamics, friction); this module holds no model of its own.

Integration: a fixed step ``dt = 1 / physics_rate``, **semi-implicit Euler**::

    qd[n+1] = qd[n] + dt * qdd(q[n], qd[n], tau[n]);     q[n+1] = q[n] + dt * qd[n+1]

with ``qdd`` from the forward dynamics (ABA) under the applied torque less viscous friction
``B qd[n]``. It is first order: symplectic for the per-joint plant's constant inertia, not
quite for M(q), so the frictionless arm's energy error grows as O(h) (0.012 J of 0.78 J over a
10 s tumble at 1 kHz, half that at 2 kHz; test_rigid_body). Coulomb friction is implicit: an
impulse of at most ``Fc dt`` per joint, the one that stops the joint if it can (solved through
M^-1 by projected Gauss-Seidel), so a joint at rest sticks while its load stays within Fc and
friction never reverses a motion. The motor torque is saturated at the effort limit (the
torque published is the one applied).

Hard stops (position limits): when a step would carry joints past a limit, a velocity impulse
through M^-1 acts on those joints only, the smallest that brings each onto its limit within the
step (velocity ``(limit - q) / dt``, zero when already there) and only ever pushes them inward;
the same impulse changes the other joints' velocities as the coupled inertia dictates (momentum
goes to them; kinetic energy only decreases). On the per-joint plant that is simply stopping the
joint.

Controllers, per joint (the last command kind a joint accepted wins):

* position: a reference r moves to the target at up to the joint's speed limit, and
  computed-torque control pulls the joint after it,
  ``tau = M(q) a + C(q, qd) qd + g(q) + B qd + Fc sign(qd)`` with ``a = Kp (r - q) - Kd qd``,
  ``Kp = wn^2``, ``Kd = 2 wn`` (:func:`computed_torque_gains`), from the plant's own model. So
  each joint obeys ``q'' + Kd q' + Kp q = Kp r``: a double pole at ``-wn``, uncoupled, whose
  impulse response is positive, so from rest and below the torque limits a joint neither
  overshoots its target nor outruns the reference's speed;
* trajectory: the same law tracks a :class:`Trajectory` (quintic Hermite between points when
  velocities and accelerations are given, cubic with velocities only, else linear) with
  ``a = qdd_ref + Kp (q_ref - q) + Kd (qd_ref - qd)`` (inverse-dynamics feed-forward): the
  error obeys ``e'' + Kd e' + Kp e = 0``;
* effort: the command is the motor torque (no compensation).

While every joint is position- or trajectory-controlled and no torque saturates, the plant's
acceleration equals ``a`` (plant and controller share the model), which the step takes as it is
instead of running the forward dynamics on the controller's own inverse dynamics: the same
motion without its rounding, so an arm held still stays exactly still and publishes exactly
``g(q)``. Otherwise (effort joints, saturation) the forward dynamics integrate the torque.

Per-joint command modes: ``command_positions`` and ``command_efforts`` take ``joints`` (names):
only those joints change kind, the others keep theirs. With some joints under effort and others
held or tracking, the controlled joints' torques come from the partitioned model
(``M_ee a_e = tau_e - n_e - M_ep a_p``; ``tau_p = M_pe a_e + M_pp a_p + n_p``), so they follow
their references whatever the effort joints do: doc/derivation.md's shoulder protocol (the shoulder
under effort, the rest held) sees ``M_11 + armature`` as the shoulder's inertia. ``mode`` is the
kind every joint shares, or MIXED; ``modes`` gives each joint's.

A new command continues, per joint, from its own controller's reference when that kind is
already active there, else from the arm's actual state.

The controllers see the true state; Gaussian noise is added only to the published samples, from
a generator seeded with ``seed``, so a run is a function of its seed and its commands.
Units: [rad], [rad/s], [rad/s^2], [N m], [s]; arrays (5,) in joint_names order.
"""

from __future__ import annotations

import bisect
import enum
import math
import pathlib
from typing import Any, NamedTuple, Optional, Sequence

from arm_kinematics.core.config import ArmConfig, is_real_number, load_parameter_file
from arm_kinematics.core.inertials import ArmInertials
from arm_kinematics.core.names import MOCK_HARDWARE_NODE
from arm_kinematics.dynamics.per_joint import (
    ArmDynamics, default_dynamics_path, load_dynamics, PerJointPlant)
from arm_kinematics.dynamics.plants import (
    DEFAULT_PLANT_MODEL, make_plant, MODEL_PARAMETER, Plant, PLANTS)
from arm_kinematics.dynamics.rigid_body import RigidBodyPlant
import numpy as np

PHYSICS_RATE_HZ = 1000.0
# Closed-loop natural frequency of the computed-torque loop, every joint [rad/s]: settles a
# 1 rad step error to 1 mrad in about 9.2 / wn = 0.37 s.
NATURAL_FREQUENCY_RAD_S = 25.0
# Semi-implicit Euler is stable for wn * dt < 2; keep well inside (the step is 1 ms by default).
MAX_FREQUENCY_STEP = 0.5
# The plants' names (dynamics.plants.PLANTS; either spelling is taken, rigid_body as rigid-body).
RIGID_BODY = RigidBodyPlant.name
PER_JOINT = PerJointPlant.name
PLANT_MODELS = PLANTS.names
# Implicit Coulomb friction: Gauss-Seidel sweeps at most, and the velocity change [rad/s] below
# which a sweep counts as converged.
COULOMB_SWEEPS = 100
COULOMB_TOLERANCE = 1e-13


class ControlMode(enum.Enum):
    """The controller in charge: the kind of the last command accepted (MIXED: per joint)."""

    POSITION = 'position'
    TRAJECTORY = 'trajectory'
    EFFORT = 'effort'
    MIXED = 'mixed'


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


def computed_torque_gains(natural_frequency: float = NATURAL_FREQUENCY_RAD_S
                          ) -> tuple[float, float]:
    """
    Return the computed-torque gains (Kp [1/s^2], Kd [1/s]) for a double pole at -wn.

    ``Kp = wn^2``, ``Kd = 2 wn``: each joint's error then obeys ``e'' + Kd e' + Kp e = 0``,
    critically damped whatever the inertia. ValueError unless wn is a finite number > 0 (not a
    bool).
    """
    if not is_real_number(natural_frequency):
        raise ValueError(f'natural frequency must be a number [rad/s], got '
                         f'{natural_frequency!r}')
    if not (math.isfinite(natural_frequency) and natural_frequency > 0.0):
        raise ValueError(f'natural frequency must be finite and > 0 rad/s, got '
                         f'{natural_frequency}')
    wn = float(natural_frequency)
    return wn ** 2, 2.0 * wn


def load_plant_model(path: str | pathlib.Path | None = None,
                     node_key: str = MOCK_HARDWARE_NODE) -> str:
    """
    Return ``dynamics.model`` of a mock parameter file (default: the packaged one).

    Spelled as :data:`PLANTS` names it; ConfigError for an unknown one.
    """
    params = load_parameter_file(path or default_dynamics_path(), node_key=node_key)
    return PLANTS.get(params.get(MODEL_PARAMETER, DEFAULT_PLANT_MODEL)).name


class Trajectory:
    """
    A joint trajectory through knots at absolute times [s], sampled as (q, qd, qdd) (5,) each.

    times (K,) strictly increasing, positions (K, 5) [rad], velocities (K, 5) [rad/s] or None,
    accelerations (K, 5) [rad/s^2] or None (only with velocities). With velocities and
    accelerations each segment is a quintic Hermite spline (position, velocity and acceleration
    matched at both knots); with velocities only, a cubic Hermite spline; without, positions
    are linear in time. Before the first knot the first position is held, after the last knot
    the last one. ``bridge``: the first segment leads from where the reference was to the
    trajectory's first point, so it is a cubic (positions and velocities matched): over a long
    wait before a point planned with a jump in acceleration (a time-optimal start) a quintic
    would swing the arm away and back.
    Every sample is a new array (never a view of the knots). Each segment is kept as its
    polynomial in the time since its first knot, so a sample costs a few vector operations.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray,
                 velocities: Optional[np.ndarray],
                 accelerations: Optional[np.ndarray] = None, bridge: bool = False) -> None:
        self.times, self.positions, self.velocities = times, positions, velocities
        self.accelerations = accelerations
        self._knot_times = [float(t) for t in times]
        h = np.diff(times)[:, None]
        p0, p1 = positions[:-1], positions[1:]
        zero = np.zeros_like(p0)
        c4 = c5 = zero
        if velocities is None:
            c1, c2, c3 = (p1 - p0) / h, zero, zero
        elif accelerations is None:
            v0, v1 = velocities[:-1], velocities[1:]
            c1 = v0
            c2 = (3.0 * (p1 - p0) / h - 2.0 * v0 - v1) / h
            c3 = (2.0 * (p0 - p1) / h + v0 + v1) / (h * h)
        else:    # quintic Hermite: q, qd, qdd given at both ends of each segment
            v0, v1 = velocities[:-1], velocities[1:]
            a0, a1 = accelerations[:-1], accelerations[1:]
            dp = p1 - p0
            c1, c2 = v0, a0 / 2.0
            c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h ** 2) / (
                2.0 * h ** 3)
            c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h ** 2) / (
                2.0 * h ** 4)
            c5 = (12.0 * dp - 6.0 * (v1 + v0) * h - (a0 - a1) * h ** 2) / (2.0 * h ** 5)
            if bridge:
                h0, dp0, w0, w1 = h[0], dp[0], v0[0], v1[0]
                c2, c3, c4, c5 = (c.copy() for c in (c2, c3, c4, c5))
                c2[0] = (3.0 * dp0 / h0 - 2.0 * w0 - w1) / h0
                c3[0] = (2.0 * -dp0 / h0 + w0 + w1) / (h0 * h0)
                c4[0] = c5[0] = 0.0
        # Per segment: q = sum_k c_k u^k (k = 0..5), u = t - times[i]; qd's and qdd's
        # coefficients follow.
        self._segments = [(c, (c[1], 2.0 * c[2], 3.0 * c[3], 4.0 * c[4], 5.0 * c[5]),
                           (2.0 * c[2], 6.0 * c[3], 12.0 * c[4], 20.0 * c[5]))
                          for c in zip(p0, c1, c2, c3, c4, c5)]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the reference position [rad], velocity [rad/s], acceleration [rad/s^2] at t."""
        knots = self._knot_times
        if t <= knots[0] or t >= knots[-1]:
            zero = np.zeros(self.positions.shape[1])
            return self.positions[0 if t <= knots[0] else -1].copy(), zero, zero.copy()
        i = bisect.bisect_right(knots, t) - 1
        u = t - knots[i]
        return tuple(_horner(coefficients, u) for coefficients in self._segments[i])


def _horner(coefficients: Sequence[np.ndarray], u: float) -> np.ndarray:
    """Return sum_k coefficients[k] u^k (a new array)."""
    value = coefficients[-1]
    for c in coefficients[-2::-1]:
        value = c + u * value
    return value + 0.0


class ArmSimulation:
    """
    The simulated arm: plant, state, controllers, fixed-step physics and noisy samples.

    ``model`` picks the plant (:data:`PLANT_MODELS`, either spelling): ``rigid-body`` from
    ``inertials``, ``per-joint`` from ``dynamics``, another plant from its keyword in
    ``truths``; each defaults to the mock's packaged truth. Starts at
    rest at ``initial_positions`` [rad] (default zeros), holding them under position control.
    ``time`` is the simulated time [s] since the start, ``steps`` the physics steps taken.
    """

    def __init__(self, arm: ArmConfig, dynamics: Optional[ArmDynamics] = None,
                 physics_rate: float = PHYSICS_RATE_HZ,
                 initial_positions: Optional[Sequence[float]] = None,
                 noise: Noise = Noise(), seed: int = 0,
                 natural_frequency: float = NATURAL_FREQUENCY_RAD_S, *,
                 model: str = DEFAULT_PLANT_MODEL,
                 inertials: Optional[ArmInertials] = None, **truths: Any) -> None:
        if not is_real_number(physics_rate):
            raise ValueError(f'physics_rate must be a number [Hz], got {physics_rate!r}')
        if not (math.isfinite(physics_rate) and physics_rate > 0.0):
            raise ValueError(f'physics_rate must be a finite rate > 0 Hz, got {physics_rate}')
        physics_rate = float(physics_rate)
        self.arm = arm
        self.physics_rate, self.dt = physics_rate, 1.0 / physics_rate
        kp, kd = computed_torque_gains(natural_frequency)
        if natural_frequency * self.dt > MAX_FREQUENCY_STEP:
            raise ValueError(f'natural frequency {natural_frequency} rad/s is too high for '
                             f'{physics_rate} Hz physics (wn * dt must be <= '
                             f'{MAX_FREQUENCY_STEP})')
        self.model = PLANTS.get(model).name
        self.dynamics = dynamics if dynamics is not None else load_dynamics()
        self.plant: Plant = make_plant(arm, model, dynamics=self.dynamics, inertials=inertials,
                                       **truths)
        self.inertials = getattr(self.plant, 'inertials', inertials)
        count = len(arm.joint_names)
        self.kp, self.kd = np.full(count, kp), np.full(count, kd)
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self._lower, self._upper = np.array(arm.lower), np.array(arm.upper)
        self._effort_limit, self._speed_limit = np.array(arm.effort), np.array(arm.velocity)
        self._max_move = self._speed_limit * self.dt    # reference step at the speed limit [rad]
        self._friction_impulse = self.plant.coulomb * self.dt     # [N m s] per step at most
        self._sticky = np.flatnonzero(self.plant.coulomb > 0.0)
        self._stuck = np.zeros(len(self.plant.coulomb), dtype=bool)   # at rest by friction
        q0 = np.zeros(count) if initial_positions is None else (
            self.check_positions(initial_positions, 'initial positions'))
        self.steps = 0
        self.q, self.qd, self.effort = q0.copy(), np.zeros(count), np.zeros(count)
        self.target = q0.copy()                       # position command [rad]
        self.q_ref, self.qd_ref = q0.copy(), np.zeros(count)
        self.effort_command = np.zeros(count)         # [N m]
        self.trajectory: Optional[Trajectory] = None
        self._modes = [ControlMode.POSITION] * count
        self._arrived = True           # the position reference has reached the target
        self._update_masks()
        self.effort = self._saturate(self._control()[0])

    @property
    def time(self) -> float:
        """Return the simulated time [s]."""
        return self.steps * self.dt

    @property
    def mode(self) -> ControlMode:
        """Return the kind every joint is under, or ControlMode.MIXED."""
        return self._kind

    @property
    def modes(self) -> tuple[ControlMode, ...]:
        """Return each joint's control kind, in joint order."""
        return tuple(self._modes)

    # --- commands (each validates fully before it changes anything) ----------------------------

    def check_positions(self, values: Sequence[float], what: str) -> np.ndarray:
        """Return values as (5,) [rad]; CommandError if the length, finiteness or limits fail."""
        return self._check_positions(values, what, np.arange(len(self.arm.joint_names)))

    def _check_positions(self, values: Sequence[float], what: str,
                         index: np.ndarray) -> np.ndarray:
        q = self._vector(values, what, len(index))
        names = [self.arm.joint_names[i] for i in index]
        outside = [f'{n} {v:.6g}' for n, v, lo, hi in zip(
            names, q, self._lower[index], self._upper[index]) if not lo <= v <= hi]
        if outside:
            raise CommandError('limits', f'{what}: {", ".join(outside)} outside the position '
                               'limits [rad]')
        return q

    def command_positions(self, values: Sequence[float],
                          joints: Optional[Sequence[str]] = None) -> None:
        """
        Track these joint positions [rad] under computed-torque control.

        ``joints`` None: every joint, values in joint order; else the names of the joints to
        put under position control (each once), values in that order; the others keep their
        command.
        """
        index = self._joint_index(joints, 'position command')
        target = self._check_positions(values, 'position command', index)
        self._switch(index, ControlMode.POSITION)
        self.target = self.target.copy()
        self.target[index] = target
        self._arrived = False

    def command_efforts(self, values: Sequence[float],
                        joints: Optional[Sequence[str]] = None) -> None:
        """
        Apply these motor torques [N m] until the next command.

        ``joints`` None: every joint, values in joint order; else the names of the joints to
        put under effort (each once), values in that order; the others keep their command (a
        held joint stays held, whatever the torque on the others).
        """
        index = self._joint_index(joints, 'effort command')
        tau = self._vector(values, 'effort command', len(index))
        over = [f'{self.arm.joint_names[i]} {v:.6g}' for i, v in zip(index, tau)
                if abs(v) > self._effort_limit[i]]
        if over:
            raise CommandError('limits', f'effort command: {", ".join(over)} beyond the effort '
                               'limits [N m]')
        self._switch(index, ControlMode.EFFORT)
        self.effort_command = self.effort_command.copy()
        self.effort_command[index] = tau

    def command_trajectory(self, joint_names: Sequence[str], times_from_start: Sequence[float],
                           positions: Sequence[Sequence[float]],
                           velocities: Sequence[Sequence[float]],
                           start_time: Optional[float] = None,
                           accelerations: Sequence[Sequence[float]] = ()) -> Trajectory:
        """
        Follow a trajectory; joints by name (every arm joint once, any order).

        times_from_start (K,) [s] after ``start_time`` [s] (None: now); positions (K, J) [rad];
        velocities (K, J) [rad/s] or K empty rows (then linear); accelerations (K, J)
        [rad/s^2] (with velocities: quintic) or empty rows or none (cubic). The path starts
        from the current reference at the current time. Returns the trajectory followed.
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
        curvatures = None
        if slopes is not None and not all(len(a) == 0 for a in accelerations):
            if len(accelerations) != len(times):
                raise CommandError('accelerations', f'trajectory: {len(accelerations)} rows of '
                                   f'accelerations for {len(times)} points')
            curvatures = np.array([self._vector(a, f'trajectory point {k} accelerations',
                                                len(order))[order]
                                   for k, a in enumerate(accelerations)])
        times = start + times
        if times[-1] <= self.time:
            raise CommandError('time', f'trajectory ends at {times[-1]:.6g} s, before now '
                               f'({self.time:.6g} s)')
        self._switch(np.arange(len(order)), ControlMode.TRAJECTORY)
        bridge = times[0] > self.time
        if bridge:      # from where the reference is now to the first point (a cubic)
            times = np.concatenate(([self.time], times))
            knots = np.vstack((self.q_ref, knots))
            slopes = None if slopes is None else np.vstack((self.qd_ref, slopes))
            if curvatures is not None:
                curvatures = np.vstack((np.zeros(len(order)), curvatures))
        self.trajectory = Trajectory(times, knots, slopes, curvatures, bridge)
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

    def _joint_index(self, joints: Optional[Sequence[str]], what: str) -> np.ndarray:
        """Return the indices of ``joints`` (None: all); CommandError naming a bad name."""
        if joints is None:
            return np.arange(len(self.arm.joint_names))
        names = list(joints)
        unknown = [str(n) for n in names if n not in self.arm.joint_names]
        if unknown:
            raise CommandError('joint names', f'{what}: unknown joint(s) {", ".join(unknown)}')
        if not names or len(set(names)) != len(names):
            raise CommandError('joint names', f'{what}: needs one or more joints, each once, '
                               f'got {", ".join(names) or "no names"}')
        return np.array([self.arm.joint_names.index(n) for n in names])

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
        self._modes = [ControlMode.POSITION] * len(q)
        self._update_masks()
        self.target = q.copy()
        self.q_ref, self.qd_ref = q.copy(), qd.copy()
        self._arrived = True

    def _switch(self, index: np.ndarray, mode: ControlMode) -> None:
        """Put joints ``index`` under ``mode``; a joint changing kind starts from its state."""
        changing = [i for i in index if self._modes[i] is not mode]
        if changing:
            self.q_ref, self.qd_ref = self.q_ref.copy(), self.qd_ref.copy()
            self.q_ref[changing] = self.q[changing]
            self.qd_ref[changing] = self.qd[changing]
            for i in changing:
                self._modes[i] = mode
            self._arrived = False
        self._update_masks()

    def _update_masks(self) -> None:
        modes = self._modes
        self._kind = modes[0] if all(m is modes[0] for m in modes) else ControlMode.MIXED
        self._position = np.array([m is ControlMode.POSITION for m in modes])
        self._tracking = np.array([m is ControlMode.TRAJECTORY for m in modes])
        self._any_held, self._any_tracking = bool(self._position.any()), bool(
            self._tracking.any())
        effort = np.flatnonzero([m is ControlMode.EFFORT for m in modes])
        self._effort_index, self._effort_block = effort, np.ix_(effort, effort)
        # Effort joints with Coulomb friction: their motion needs the plant's implicit friction.
        self._effort_sticks = bool(np.any(self.plant.coulomb[effort] > 0.0))

    # --- physics -------------------------------------------------------------------------------

    def step(self, count: int = 1) -> None:
        """Advance the simulation by ``count`` physics steps of dt."""
        dt, lower, upper = self.dt, self._lower, self._upper
        plant, coulomb = self.plant, len(self._sticky) > 0
        low, high = -self._effort_limit, self._effort_limit
        count_nonzero, maximum, minimum = np.count_nonzero, np.maximum, np.minimum
        for _ in range(count):
            q, qd = self.q, self.qd
            command, qdd = self._control()
            tau = minimum(maximum(command, low), high)
            if qdd is None or count_nonzero(tau != command):
                qdd = plant.forward_dynamics(q, qd, tau - plant.damping * qd)
                qd_next = qd + dt * qdd
                if coulomb:
                    qd_next = self._coulomb_friction(q, qd_next)
            else:       # the controller's own acceleration: see the module's docstring
                qd_next = qd + dt * qdd
            q_next = q + dt * qd_next
            if count_nonzero(q_next < lower) or count_nonzero(q_next > upper):
                q_next, qd_next = self._hard_stop(q, qd_next, q_next)
            self.q, self.qd, self.effort = q_next, qd_next, tau
            self.steps += 1

    def run_for(self, seconds: float) -> None:
        """Advance by the whole number of steps nearest to ``seconds`` [s]."""
        self.step(int(round(seconds * self.physics_rate)))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return the plant's holding torque g(q) [N m]."""
        return self.plant.gravity(np.asarray(q, dtype=float))

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return the plant's qdd [rad/s^2] under torque tau [N m], friction B qd + Fc sign(qd)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        return self.plant.forward_dynamics(q, qd, np.asarray(tau, dtype=float)
                                           - self.plant.friction(qd))

    def _coulomb_friction(self, q: np.ndarray, qd_free: np.ndarray) -> np.ndarray:
        """
        Return the velocities after this step's Coulomb friction impulse, at most Fc dt each.

        The impulse p (on the sticky joints) gives qd = qd_free - M^-1 p with, per joint,
        p = Fc dt sign(qd) when it slides and |p| <= Fc dt when it stops: projected
        Gauss-Seidel on M^-1 (one sweep on the per-joint plant), a sliding guess first.
        """
        sticky, bound = self._sticky, self._friction_impulse
        inverse_mass = self.plant.inverse_mass_matrix(q)
        slide = np.zeros_like(qd_free)
        slide[sticky] = bound[sticky] * np.sign(qd_free[sticky])
        qd = qd_free - inverse_mass @ slide
        if np.all(qd[sticky] * qd_free[sticky] > 0.0):
            self._stuck[:] = False
            return qd                 # every sticky joint keeps sliding the same way
        held = self._held_as_before(inverse_mass, qd_free, slide)
        if held is not None:
            return held
        return self._friction_by_sweeps(inverse_mass, qd_free)

    def _held_as_before(self, inverse_mass: np.ndarray, qd_free: np.ndarray,
                        slide: np.ndarray) -> Optional[np.ndarray]:
        """
        Return the velocities if last step's stuck joints stay stuck and the rest slide on.

        The impulses holding the stuck joints still solve one small linear system; the answer
        is the friction problem's (unique: M^-1 is positive definite) when every holding
        impulse is within its bound and every other sticky joint keeps its direction. Else
        None, and the sweeps decide. The common case of a joint at rest costs one solve.
        """
        stuck = np.flatnonzero(self._stuck)
        if len(stuck) == 0:
            return None
        impulse = slide.copy()
        impulse[stuck] = 0.0
        impulse[stuck] = np.linalg.solve(inverse_mass[np.ix_(stuck, stuck)],
                                         qd_free[stuck] - inverse_mass[stuck] @ impulse)
        if np.any(np.abs(impulse[stuck]) > self._friction_impulse[stuck]):
            return None
        qd = qd_free - inverse_mass @ impulse
        sliding = self._sticky[~self._stuck[self._sticky]]
        if np.any(qd[sliding] * qd_free[sliding] <= 0.0):
            return None
        qd[stuck] = 0.0
        return qd

    def _friction_by_sweeps(self, inverse_mass: np.ndarray, qd_free: np.ndarray) -> np.ndarray:
        """Return the velocities after the friction impulse, by projected Gauss-Seidel."""
        sticky, bound = self._sticky, self._friction_impulse
        impulse, qd = np.zeros_like(qd_free), qd_free.copy()
        for _ in range(COULOMB_SWEEPS):
            largest = 0.0
            for i in sticky:
                wanted = impulse[i] + qd[i] / inverse_mass[i, i]
                new = min(max(wanted, -bound[i]), bound[i])
                change = new - impulse[i]
                if change != 0.0:
                    qd -= inverse_mass[:, i] * change
                    impulse[i] = new
                    largest = max(largest, abs(change * inverse_mass[i, i]))
            if largest <= COULOMB_TOLERANCE:
                break
        stuck = sticky[np.abs(impulse[sticky]) < bound[sticky]]
        qd[stuck] = 0.0
        self._stuck[:] = False
        self._stuck[stuck] = True
        return qd

    def _hard_stop(self, q: np.ndarray, qd: np.ndarray,
                   q_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (q_next, qd_next) after the hard stops' impulse (see the module's docstring).

        A small linear complementarity problem: the impulse lam on the active joints solves
        (M^-1)_aa lam = (limit - q_a) / dt - qd_a and must push each inwards; an inactive joint
        must end within its limits. Solved by principal pivoting with the least-index rule
        (Murty's; finite for the positive definite M^-1): one joint in or out of the active
        set at a time, starting from those the free step carries past a limit.
        """
        lower, upper, dt = self._lower, self._upper, self.dt
        inverse_mass = self.plant.inverse_mass_matrix(q)
        high = q_next > upper
        active = high | (q_next < lower)
        if np.count_nonzero(active) == 1:
            # One joint past a limit (the common case): its impulse always pushes inwards.
            j = int(np.argmax(active))
            limit = upper[j] if high[j] else lower[j]
            wanted = (limit - q[j]) / dt
            qd_next = qd + inverse_mass[:, j] * ((wanted - qd[j]) / inverse_mass[j, j])
            qd_next[j] = wanted
            q_next = q + dt * qd_next
            q_next[j] = limit
            if not (np.count_nonzero(q_next > upper) or np.count_nonzero(q_next < lower)):
                return q_next, qd_next
        for _ in range(2 ** len(q) + 1):
            index = np.flatnonzero(active)
            qd_next, q_next = qd, q + dt * qd
            if len(index):
                limit = np.where(high, upper, lower)[index]
                wanted = (limit - q[index]) / dt
                if len(index) == 1:
                    impulse = (wanted - qd[index]) / inverse_mass[index[0], index[0]]
                else:
                    impulse = np.linalg.solve(inverse_mass[np.ix_(index, index)],
                                              wanted - qd[index])
                outwards = np.where(high[index], impulse > 0.0, impulse < 0.0)
                if outwards.any():
                    active[index[np.argmax(outwards)]] = False
                    continue
                qd_next = qd + inverse_mass[:, index] @ impulse
                qd_next[index] = wanted
                q_next = q + dt * qd_next
                q_next[index] = limit
            beyond_high = q_next > upper
            joining = (beyond_high | (q_next < lower)) & ~active
            if not joining.any():
                return q_next, qd_next
            first = int(np.argmax(joining))
            active[first], high[first] = True, beyond_high[first]
        # Not settled (never seen): stop the offending joints where they are.
        stopped = (q_next > upper) | (q_next < lower)
        qd_next = qd_next.copy()
        qd_next[stopped] = 0.0
        return np.clip(q_next, lower, upper), qd_next

    def _control(self) -> tuple[np.ndarray, Optional[np.ndarray]]:
        """
        Return this step's motor torque command [N m], advancing the references.

        With it, the acceleration [rad/s^2] the plant will take under that torque when every
        joint is controlled (None when a joint is under effort).
        """
        kind = self._kind
        if kind is ControlMode.EFFORT:
            return self.effort_command, None
        q, qd = self.q, self.qd
        if kind is ControlMode.POSITION:
            if not self._arrived:
                move = np.minimum(np.maximum(self.target - self.q_ref, -self._max_move),
                                  self._max_move)
                self.q_ref = self.q_ref + move
                self._arrived = not np.count_nonzero(self.q_ref != self.target)
            qdd = self.kp * (self.q_ref - q) - self.kd * qd
        elif kind is ControlMode.TRAJECTORY:
            self.q_ref, self.qd_ref, qdd_ref = self.trajectory.sample(self.time)
            qdd = qdd_ref + self.kp * (self.q_ref - q) + self.kd * (self.qd_ref - qd)
        else:
            return self._mixed_control()
        return self.plant.inverse_dynamics(q, qd, qdd) + self.plant.friction(qd), qdd

    def _mixed_control(self) -> tuple[np.ndarray, Optional[np.ndarray]]:
        """Return :meth:`_control`'s answer when joints are under different kinds."""
        q, qd = self.q, self.qd
        qdd = np.zeros(len(q))
        held, tracking = self._position, self._tracking
        if self._any_held:
            if not self._arrived:
                move = np.minimum(np.maximum(self.target - self.q_ref, -self._max_move),
                                  self._max_move)
                self.q_ref = np.where(held, self.q_ref + move, self.q_ref)
                self._arrived = not np.count_nonzero((self.q_ref != self.target) & held)
            qdd = np.where(held, self.kp * (self.q_ref - q) - self.kd * qd, qdd)
        if self._any_tracking:
            reference, rate, qdd_ref = self.trajectory.sample(self.time)
            self.q_ref = np.where(tracking, reference, self.q_ref)
            self.qd_ref = np.where(tracking, rate, self.qd_ref)
            qdd = np.where(tracking, qdd_ref + self.kp * (self.q_ref - q)
                           + self.kd * (self.qd_ref - qd), qdd)
        friction = self.plant.friction(qd)
        effort = self._effort_index
        if not len(effort):
            return self.plant.inverse_dynamics(q, qd, qdd) + friction, qdd
        # The effort joints' accelerations follow from their torques and the others' motion
        # (qdd is 0 on them so far): the forward dynamics of the whole torque vector,
        # partitioned, M_ee qdd_e = tau_e - n_e - M_ep qdd_p.
        mass = self.plant.mass_matrix(q)
        bias = self.plant.nonlinear_effects(q, qd) + friction
        command = self.effort_command
        if len(effort) == 1:
            j = effort[0]
            qdd[j] = (command[j] - bias[j] - mass[j] @ qdd) / mass[j, j]
            tau = mass @ qdd + bias
            tau[j] = command[j]
        else:
            rest = command[effort] - bias[effort] - mass[effort] @ qdd
            qdd[effort] = np.linalg.solve(mass[self._effort_block], rest)
            tau = mass @ qdd + bias
            tau[effort] = command[effort]
        return tau, (None if self._effort_sticks else qdd)

    def _saturate(self, tau: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(tau, -self._effort_limit), self._effort_limit)

    # --- sensing -------------------------------------------------------------------------------

    def sample(self) -> Sample:
        """Return the current state with the configured noise (the generator advances)."""
        noise = self._rng.standard_normal((3, len(self.q)))
        return Sample(self.time, self.q + self.noise.position * noise[0],
                      self.qd + self.noise.velocity * noise[1],
                      self.effort + self.noise.effort * noise[2])
