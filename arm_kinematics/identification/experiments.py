"""
The schedule of the identification experiments: what to command when, and the phase labels.

Plain numpy, no ROS: :mod:`arm_kinematics.identification.runner` runs what this module plans
(sysid_node sends its commands over ros2_control's topics) and labels what it records with
these windows. From doc/derivation.md §Identification, the
three experiments, on every moving joint at once (the model is per joint), from rest at a
centre pose c [rad] (J,):

1. hold still at c + each of ``hold_offsets`` (label ``hold``): G. Several poses separate
   gc from gs; one pose gives the holding torque there, as in doc/derivation.md;
2. constant velocity (label ``velocity``): from c - D/2 at ``speed_fraction`` of each speed
   limit to c + D/2 and back, D = speed (ramp_time + cruise_time): B;
3. a torque step from rest at c (label ``torque_step``): the holding torque plus
   T_I = ``step_torque_fraction`` of the effort limit for ``step_time`` s, once each way: I.

(1) and (2) are one joint trajectory (:func:`motion_plan`): cubic Hermite knots with
velocities, so holds are constant, ramps have constant acceleration and cruises constant speed,
timed from an absolute start; the phase windows are exact in the stream's time. (3) is an
effort command whose start shows in the stream (:func:`step_torques`; the runner labels from
the first sample carrying the step torque). Optionally a Fourier excitation follows
(:func:`design_excitation`, :func:`excitation_plan`, label ``excitation``), for least
squares. Joints that are not moving hold c (and their holding torque during the steps).
Times [s], positions [rad], velocities [rad/s], torques [N m]; vectors (J,) in joint order.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Optional, Sequence

from arm_kinematics.core.config import ArmConfig, is_real_number
from arm_kinematics.dynamics.per_joint import ArmDynamics, PARAMETER_NAMES
from arm_kinematics.identification.excitation import fourier_excitation, FourierExcitation
from arm_kinematics.identification.per_joint import (
    FitResult, PHASE_HOLD, PHASE_TORQUE_STEP, PHASE_VELOCITY)
import numpy as np

PHASE_EXCITATION = 'excitation'
PHASE_NONE = ''                 # moves, settling, braking: no experiment
MIN_MOVE_TIME = 0.5             # shortest move between poses [s]
MOVE_PEAK_FACTOR = 1.5          # a rest-to-rest cubic peaks at 1.5 x its mean speed
STEP_RESPONSE_SHARE = 0.5       # a sample shows the step once its torque moved this share of T_I
EXCITATION_KNOT_PERIOD = 0.02   # knots of the excitation trajectory [s] (Hermite: error ~1e-8 rad)
TIME_EPSILON = 1e-9             # [s], for comparing planned times
# doc/derivation.md's table (Q3), the shoulder held horizontal: |G| = 0.882 N m (gc, at q = 0),
# B = 0.079994 N m s/rad, I = 0.052051 kg m^2 (from a T_I = 1.0 N m step). doc/derivation.md gives
# G's magnitude; under the chain's axes gravity pulls a level shoulder towards positive q, so
# the torque that holds it is negative: gc = -0.882 N m.
DERIVATION_TABLE = {'shoulder': {'gravity_cos': -0.882, 'damping': 0.079994,
                                 'inertia': 0.052051}}


@dataclasses.dataclass(frozen=True)
class ExperimentSettings:
    """
    How the experiments run; each field validated on construction (ValueError naming it).

    hold_offsets [rad]: hold poses relative to the centre (at least one); hold_time [s] still
    at each, after settle_time [s]; speed_fraction (0..1] of each speed limit for the velocity
    runs, reached in ramp_time [s] and kept for cruise_time [s]; step_torque_fraction (0..1] of
    each effort limit, applied for step_time [s]; return_time [s] to brake and come back after
    a step; excitation_seconds [s] of Fourier excitation (rounded up to whole periods) from
    excitation_seed; lead_time [s]: trajectories start this long after the latest sample, in
    stream time. It must cover the command's way to the arm: the 20 s excitation is a
    JointTrajectory of 1000 points (120 kB), 10-40 ms of Python to build, send and receive on
    a quiet machine, and a simulation at real_time_factor 10 runs 0.1-0.4 s meanwhile; at
    0.3 s, 3 of 16 runs on a busy machine started the excitation late (the mock warns).
    """

    hold_offsets: tuple[float, ...] = (0.0, 0.5, -0.5)
    hold_time: float = 1.0
    settle_time: float = 0.5
    speed_fraction: float = 0.25
    ramp_time: float = 0.3
    cruise_time: float = 1.5
    step_torque_fraction: float = 0.1
    step_time: float = 0.1
    return_time: float = 1.0
    excitation_seconds: float = 20.0
    excitation_seed: int = 0
    lead_time: float = 1.0

    def __post_init__(self) -> None:
        """Validate every field (ValueError naming it); store the numbers as plain floats."""
        try:
            offsets = tuple(self.hold_offsets)
        except TypeError:
            offsets = ()
        if not offsets or not all(is_real_number(v) and math.isfinite(v) for v in offsets):
            raise ValueError(f'hold_offsets must be one or more finite angles [rad], got '
                             f'{self.hold_offsets!r}')
        object.__setattr__(self, 'hold_offsets', tuple(float(v) for v in offsets))
        for name in ('hold_time', 'settle_time', 'ramp_time', 'cruise_time', 'step_time',
                     'return_time', 'lead_time'):
            value = self._number(name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and > 0 s, got {value}')
        for name in ('speed_fraction', 'step_torque_fraction'):
            value = self._number(name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f'{name} must be in (0, 1], got {value}')
        value = self._number('excitation_seconds')
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f'excitation_seconds must be finite and >= 0 s, got {value}')
        seed = self.excitation_seed
        if not isinstance(seed, numbers.Integral) or isinstance(seed, (bool, np.bool_)):
            raise ValueError(f'excitation_seed must be an integer, got {seed!r}')
        object.__setattr__(self, 'excitation_seed', int(seed))

    def _number(self, name: str) -> float:
        """Store field ``name`` as a plain float and return it; ValueError unless a number."""
        value: Any = getattr(self, name)
        if not is_real_number(value):
            raise ValueError(f'{name} must be a number, got {value!r}')
        object.__setattr__(self, name, float(value))
        return float(value)


@dataclasses.dataclass(frozen=True)
class PhaseWindow:
    """Samples stamped begin <= t < end [s] belong to the experiment ``label``."""

    label: str
    begin: float
    end: float


@dataclasses.dataclass(frozen=True)
class TrajectoryPlan:
    """
    A joint trajectory from an absolute ``start`` [s] and the phase windows it makes.

    times (K,) [s] from start, strictly increasing from 0; positions [rad] and velocities
    [rad/s] (K, J) at the knots (cubic Hermite between them); phases in absolute time.
    """

    start: float
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    phases: tuple[PhaseWindow, ...]

    @property
    def end(self) -> float:
        """Return the absolute time of the last knot [s]."""
        return self.start + float(self.times[-1])


class _Knots:
    """Knots appended in time order; moves between rest poses; windows in plan time."""

    def __init__(self, position: np.ndarray) -> None:
        self.times, self.positions = [0.0], [position.copy()]
        self.velocities = [np.zeros_like(position)]
        self.windows: list[tuple[str, float, float]] = []

    @property
    def now(self) -> float:
        return self.times[-1]

    @property
    def here(self) -> np.ndarray:
        return self.positions[-1]

    def add(self, duration: float, position: np.ndarray, velocity: np.ndarray) -> None:
        self.times.append(self.now + duration)
        self.positions.append(np.array(position, dtype=float))
        self.velocities.append(np.array(velocity, dtype=float))

    def move(self, target: np.ndarray, speed: np.ndarray) -> None:
        """Rest to rest to ``target`` with a cubic peaking at ``speed`` at most (if it moves)."""
        distance = np.abs(target - self.here)
        if not np.any(distance > 0.0):
            return
        with np.errstate(divide='ignore', invalid='ignore'):
            needed = np.where(distance > 0.0, MOVE_PEAK_FACTOR * distance / speed, 0.0)
        self.add(max(MIN_MOVE_TIME, float(np.max(needed))), target, np.zeros_like(target))

    def stay(self, duration: float, label: str = PHASE_NONE, delay: float = 0.0) -> None:
        """Stay put for delay + duration, labelling the last ``duration``."""
        if label:
            self.windows.append((label, self.now + delay, self.now + delay + duration))
        self.add(delay + duration, self.here, np.zeros_like(self.here))

    def plan(self, start: float) -> TrajectoryPlan:
        return TrajectoryPlan(float(start), np.array(self.times), np.array(self.positions),
                              np.array(self.velocities),
                              tuple(PhaseWindow(label, start + a, start + b)
                                    for label, a, b in self.windows))


def motion_plan(arm: ArmConfig, centre: Sequence[float], moving: Sequence[bool],
                settings: ExperimentSettings, start: float) -> TrajectoryPlan:
    """
    Plan experiments (1) and (2) from rest at ``centre``, starting at ``start`` [s].

    Holds at centre + each offset, then the velocity runs up and back down through the
    centre, ending at rest at the centre. ValueError naming the joint if the plan leaves the
    position limits.
    """
    centre, moving = _vector(centre, arm), _mask(moving, arm)
    limit = np.array(arm.velocity)
    move_speed = settings.speed_fraction * limit
    knots = _Knots(centre)
    knots.stay(settings.lead_time)      # a late trajectory still starts at rest
    for offset in settings.hold_offsets:
        knots.move(centre + offset * moving, move_speed)
        knots.stay(settings.hold_time, PHASE_HOLD, delay=settings.settle_time)
    speed = settings.speed_fraction * limit * moving
    ramp, cruise = settings.ramp_time, settings.cruise_time
    travel = speed * (ramp + cruise)
    knots.move(centre - travel / 2.0, move_speed)
    knots.stay(settings.settle_time)
    for sign in (1.0, -1.0):
        w = sign * speed
        begin = knots.here
        knots.add(ramp, begin + w * ramp / 2.0, w)
        knots.windows.append((PHASE_VELOCITY, knots.now, knots.now + cruise))
        knots.add(cruise, begin + w * (ramp / 2.0 + cruise), w)
        knots.add(ramp, begin + sign * travel, np.zeros_like(w))
        knots.stay(settings.settle_time)
    knots.move(centre, move_speed)
    knots.stay(settings.settle_time)
    plan = knots.plan(start)
    check_within_limits(arm, plan.positions, 'the experiments')
    return plan


def step_torques(arm: ArmConfig, holding: Sequence[float], moving: Sequence[bool],
                 settings: ExperimentSettings, direction: float) -> np.ndarray:
    """
    Return the effort command of a torque step: holding torque + direction T_I on moving joints.

    holding [N m] (J,): the torque that holds the arm at rest (measured). ValueError naming the
    joint if the command exceeds its effort limit.
    """
    holding, moving = _vector(holding, arm), _mask(moving, arm)
    effort = np.array(arm.effort)
    command = holding + direction * settings.step_torque_fraction * effort * moving
    over = [f'{name} {value:.4g} N m' for name, value, limit in zip(
        arm.joint_names, command, effort) if abs(value) > limit]
    if over:
        raise ValueError(f'the torque step needs {", ".join(over)}, beyond the effort limits: '
                         'lower step_torque_fraction')
    return command


def step_window(begin: float, settings: ExperimentSettings) -> PhaseWindow:
    """Return the window of a torque step whose first sample is stamped ``begin`` [s]."""
    return PhaseWindow(PHASE_TORQUE_STEP, begin, begin + settings.step_time)


def step_started(effort: Sequence[float], holding: Sequence[float], command: Sequence[float],
                 moving: Sequence[bool]) -> bool:
    """Return whether a sample's effort [N m] shows the step (moved halfway to the command)."""
    effort, holding, command = (np.asarray(v, dtype=float) for v in (effort, holding, command))
    change = np.abs(command - holding)
    moved = np.abs(effort - holding) > STEP_RESPONSE_SHARE * change
    return bool(np.any(moved & np.asarray(moving, dtype=bool) & (change > 0.0)))


def model_for_excitation(fit: Optional[FitResult], fallback: ArmDynamics,
                         joint_names: Sequence[str]) -> ArmDynamics:
    """
    Return the model to keep an excitation within the torque limits: the fit where it is usable.

    Each parameter of a joint in ``fit`` replaces the fallback's when it is finite (and, for
    inertia, > 0; damping and Coulomb >= 0); everything else comes from ``fallback``.
    """
    values = {name: list(getattr(fallback, name)) for name in PARAMETER_NAMES}
    for joint in fit.joints if fit is not None else ():
        if joint.joint not in joint_names:
            continue
        j = list(joint_names).index(joint.joint)
        for name, estimate in joint.parameters.items():
            value = estimate.value
            usable = math.isfinite(value) and (
                value > 0.0 if name == 'inertia' else
                value >= 0.0 if name in ('damping', 'coulomb') else True)
            if usable:
                values[name][j] = value
    return ArmDynamics(**{name: tuple(v) for name, v in values.items()})


def design_excitation(arm: ArmConfig, dynamics: ArmDynamics, centre: Sequence[float],
                      moving: Sequence[bool], settings: ExperimentSettings) -> FourierExcitation:
    """
    Design the Fourier excitation from rest at ``centre``; joints not moving keep still there.

    :func:`~arm_kinematics.identification.excitation.fourier_excitation` within the limits
    (ValueError when the centre is too near a limit), its coefficients zeroed for the other
    joints.
    """
    centre, moving = _vector(centre, arm), _mask(moving, arm)
    design = fourier_excitation(arm, dynamics, seed=settings.excitation_seed, start=centre)
    keep = moving[:, None]
    return FourierExcitation(design.base_frequency,
                             np.where(moving, design.offset, centre),
                             np.where(keep, design.a, 0.0), np.where(keep, design.b, 0.0))


def excitation_plan(excitation: FourierExcitation, settings: ExperimentSettings,
                    start: float) -> TrajectoryPlan:
    """
    Plan the excitation as trajectory knots every EXCITATION_KNOT_PERIOD s from ``start`` [s].

    Whole periods (at least one) covering excitation_seconds, from rest at its start pose back
    to it, then settle_time at rest; the window ``excitation`` covers the periods.
    """
    periods = max(1, math.ceil(settings.excitation_seconds / excitation.period - TIME_EPSILON))
    duration = periods * excitation.period
    count = int(round(duration / EXCITATION_KNOT_PERIOD))
    times = settings.lead_time + np.linspace(0.0, duration, count + 1)
    q, qd, _ = excitation.evaluate(times - settings.lead_time)
    rest = q[0]
    times = np.concatenate(([0.0], times, [times[-1] + settings.settle_time]))
    positions = np.vstack((rest, q, q[-1]))
    velocities = np.vstack((np.zeros_like(rest), qd, np.zeros_like(rest)))
    velocities[[1, -2]] = 0.0          # exactly at rest at the ends (the series is, to 1e-16)
    window = PhaseWindow(PHASE_EXCITATION, start + settings.lead_time,
                         start + settings.lead_time + duration)
    return TrajectoryPlan(float(start), times, positions, velocities, (window,))


def label_samples(times: Sequence[float], windows: Sequence[PhaseWindow]) -> np.ndarray:
    """Return each sample's phase label (N,): its window's, or '' outside every window."""
    times = np.asarray(times, dtype=float)
    labels = np.full(len(times), PHASE_NONE, dtype=object)
    for window in windows:
        labels[(times >= window.begin) & (times < window.end)] = window.label
    return labels.astype(str)


def outside(times: Sequence[float], windows: Sequence[PhaseWindow]) -> np.ndarray:
    """Return a mask (N,) of the samples outside every window."""
    times = np.asarray(times, dtype=float)
    keep = np.ones(len(times), dtype=bool)
    for window in windows:
        keep &= (times < window.begin) | (times >= window.end)
    return keep


def check_within_limits(arm: ArmConfig, positions: np.ndarray, what: str) -> None:
    """Raise ValueError naming each joint whose planned positions (K, J) leave its limits."""
    positions = np.atleast_2d(positions)
    low, high = positions.min(axis=0), positions.max(axis=0)
    outside = [f'{name} [{a:.3f}, {b:.3f}] rad (limits [{lo:.3f}, {hi:.3f}])'
               for name, a, b, lo, hi in zip(arm.joint_names, low, high, arm.lower, arm.upper)
               if a < lo or b > hi]
    if outside:
        raise ValueError(f'{what} would take {"; ".join(outside)}: start them nearer '
                         'mid-range or shorten the motion')


def _vector(values: Sequence[float], arm: ArmConfig) -> np.ndarray:
    vector = np.array(values, dtype=float).reshape(-1)
    if vector.shape != (len(arm.joint_names),) or not np.all(np.isfinite(vector)):
        raise ValueError(f'expected {len(arm.joint_names)} finite values, got {list(values)}')
    return vector


def _mask(values: Sequence[bool], arm: ArmConfig) -> np.ndarray:
    mask = np.array(values, dtype=bool).reshape(-1)
    if mask.shape != (len(arm.joint_names),):
        raise ValueError(f'expected {len(arm.joint_names)} flags, got {list(values)}')
    return mask
