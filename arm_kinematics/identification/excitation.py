"""
Excitation for the identification: a finite Fourier series within the arm's limits (no ROS).

:func:`fourier_excitation` designs a Swevers-style :class:`FourierExcitation` per joint, from
rest at a start pose, scaled within a share of each position range, velocity, acceleration and
torque limit and chosen for the best conditioned regressor; :func:`whole_arm_excitation` one
for every joint at once, for the rigid-body fit, kept in a cache whose key covers this module's
and the regressor's source (a changed algorithm never reuses a stale design). The synthetic
logs of an excitation (the models' exact responses) are the tests' (test/reference.py).
Units: rad, rad/s, rad/s^2, N m, s, Hz.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

from arm_kinematics.core.config import ArmConfig, default_config
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics, regressor
import numpy as np

EXCITATION_HARMONICS = 5
EXCITATION_BASE_FREQUENCY = 0.1   # [Hz]: period 10 s, harmonics up to 0.5 Hz
EXCITATION_MARGIN = 0.8           # use this share of each velocity, acceleration, torque limit
#                                   and of the position range (centred)
EXCITATION_ACCELERATION_LIMIT = 10.0   # [rad/s^2], the arm config has none
EXCITATION_CANDIDATES = 16        # random designs per joint; the best conditioned one is kept
EXCITATION_CHECK_SAMPLES = 4000   # samples of one period on which the limits are checked
EXCITATION_CHECK_MARGIN = 1e-4    # ... and the scale kept this much lower: a sampled maximum
#                                   misses the true one by up to (pi harmonics / samples)^2 / 2
TORQUE_BISECTIONS = 40


@dataclasses.dataclass(frozen=True)
class FourierExcitation:
    """
    A finite Fourier series per joint (Swevers et al.), periodic, from rest to rest.

    q_j(t) = q0_j + sum_l (a_jl sin(l w t) - b_jl cos(l w t)) / (l w), w = 2 pi base_frequency,
    so qd_j = sum_l a_jl cos(l w t) + b_jl sin(l w t). offset q0 [rad] (J,); a, b [rad/s]
    (J, harmonics). With sum_l a_jl = 0 and sum_l l b_jl = 0 the joint is at rest at t = 0.
    """

    base_frequency: float
    offset: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def period(self) -> float:
        """Return the period [s]."""
        return 1.0 / self.base_frequency

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q [rad], qd [rad/s], qdd [rad/s^2], each (N, J), at times t [s] (N,)."""
        omega = 2.0 * math.pi * self.base_frequency * np.arange(1, self.a.shape[1] + 1)
        phase = np.asarray(t, dtype=float)[:, None] * omega
        sin, cos = np.sin(phase), np.cos(phase)
        q = self.offset + sin @ (self.a / omega).T - cos @ (self.b / omega).T
        qd = cos @ self.a.T + sin @ self.b.T
        qdd = cos @ (self.b * omega).T - sin @ (self.a * omega).T
        return q, qd, qdd


def fourier_excitation(arm: Optional[ArmConfig] = None, dynamics: Optional[ArmDynamics] = None,
                       *, seed: int = 0, harmonics: int = EXCITATION_HARMONICS,
                       base_frequency: float = EXCITATION_BASE_FREQUENCY,
                       start: Optional[Sequence[float]] = None,
                       acceleration_limit: float | Sequence[float] =
                       EXCITATION_ACCELERATION_LIMIT,
                       margin: float = EXCITATION_MARGIN,
                       candidates: int = EXCITATION_CANDIDATES) -> FourierExcitation:
    """
    Design an excitation from rest at ``start`` [rad] (default: mid-range), deterministic.

    Per joint, EXCITATION_CANDIDATES random coefficient sets are each scaled to stay within
    ``margin`` of the position range (centred), the velocity limit, ``acceleration_limit``
    [rad/s^2] and the torque limit (torque by ArmDynamics.torque), and the one whose
    unit-scaled regressor is best conditioned is kept. ValueError when the start pose is not
    within the shrunk range or needs more than the torque limit to hold.
    """
    arm = arm or default_config()
    dynamics = dynamics or load_dynamics()
    start, low, high = _band(np.array(arm.lower), np.array(arm.upper), start, margin)
    rng = np.random.default_rng(seed)
    harmonic = np.arange(1, harmonics + 1, dtype=float)
    omega = 2.0 * math.pi * base_frequency * harmonic
    t = np.linspace(0.0, 1.0 / base_frequency, EXCITATION_CHECK_SAMPLES, endpoint=False)
    best = [(math.inf, None)] * len(start)
    for _ in range(candidates):
        a, b = _at_rest(rng.standard_normal((len(start), harmonics)),
                        rng.standard_normal((len(start), harmonics)))
        unit = FourierExcitation(base_frequency, start + (b / omega).sum(axis=1), a, b)
        scale = _excitation_scale(unit, start, t, low, high, arm, dynamics, acceleration_limit,
                                  margin)
        q, qd, qdd = _scaled(unit, start, scale).evaluate(t)
        for j in range(len(start)):
            columns = regressor(q[:, j], qd[:, j], qdd[:, j])
            columns = columns / np.maximum(np.linalg.norm(columns, axis=0), 1e-300)
            condition = np.linalg.cond(columns) if scale[j] > 0 else math.inf
            if condition < best[j][0]:
                best[j] = (condition, (a[j] * scale[j], b[j] * scale[j]))
    if any(design is None for _, design in best):
        raise ValueError('no excitation fits the limits: the start pose needs more torque to '
                         'hold than the torque limit allows')
    a = np.array([design[0] for _, design in best])
    b = np.array([design[1] for _, design in best])
    return FourierExcitation(base_frequency, start + (b / omega).sum(axis=1), a, b)


def _scaled(unit: FourierExcitation, start: np.ndarray, scale: np.ndarray) -> FourierExcitation:
    omega = 2.0 * math.pi * unit.base_frequency * np.arange(1, unit.a.shape[1] + 1)
    b = unit.b * scale[:, None]
    return FourierExcitation(unit.base_frequency, start + (b / omega).sum(axis=1),
                             unit.a * scale[:, None], b)


def _band(lower: np.ndarray, upper: np.ndarray, start: Optional[Sequence[float]],
          margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return (start, low, high) [rad]: the start pose and the range shrunk to its margin.

    The start defaults to mid-range; the range keeps its centred ``margin`` share. A joint
    without position limits (a continuous one) ranges over one turn about its start (default
    0). ValueError when the start is outside the range.
    """
    unbounded = ~(np.isfinite(lower) & np.isfinite(upper))
    if np.any(unbounded):
        centre = np.zeros(len(lower)) if start is None else np.asarray(start, dtype=float)
        lower = np.where(unbounded, centre - math.pi, lower)
        upper = np.where(unbounded, centre + math.pi, upper)
    shrink = (1.0 - margin) / 2.0 * (upper - lower)
    low, high = lower + shrink, upper - shrink
    start = (lower + upper) / 2.0 if start is None else np.asarray(start, dtype=float)
    if np.any(start < low) or np.any(start > high):
        raise ValueError(f'start {start} is not within {margin:.0%} of the position range')
    return start, low, high


def _at_rest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return coefficients (J, H) projected to rest at t = 0: sum_l a_l = sum_l l b_l = 0."""
    harmonic = np.arange(1, a.shape[1] + 1, dtype=float)
    return (a - a.mean(axis=1, keepdims=True),
            b - np.outer(b @ harmonic, harmonic) / (harmonic @ harmonic))


def _kinematic_scale(design: FourierExcitation, start: np.ndarray, t: np.ndarray,
                     low: np.ndarray, high: np.ndarray, velocity_limit,
                     acceleration_limit) -> np.ndarray:
    """
    Return the largest per-joint scale (J,) of the design within the kinematic limits.

    In [low, high] [rad], within the velocity [rad/s] and acceleration [rad/s^2] limits, on
    the samples t [s].
    """
    q, qd, qdd = design.evaluate(t)
    deviation = q - start
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.minimum.reduce([
            np.where(deviation.max(0) > 0, (high - start) / deviation.max(0), np.inf),
            np.where(deviation.min(0) < 0, (low - start) / deviation.min(0), np.inf),
            np.asarray(velocity_limit, dtype=float) / np.abs(qd).max(0),
            np.asarray(acceleration_limit, dtype=float) / np.abs(qdd).max(0)])


def _excitation_scale(unit: FourierExcitation, start: np.ndarray, t: np.ndarray,
                      low: np.ndarray, high: np.ndarray, arm: ArmConfig,
                      dynamics: ArmDynamics, acceleration_limit, margin: float) -> np.ndarray:
    """Largest per-joint scale (J,) of the unit design within every limit."""
    q, qd, qdd = unit.evaluate(t)
    deviation = q - start
    scale = _kinematic_scale(unit, start, t, low, high, margin * np.array(arm.velocity),
                             acceleration_limit)
    torque_limit = margin * np.array(arm.effort)

    def within(s: np.ndarray) -> np.ndarray:
        tau = dynamics.torque(start + s * deviation, s * qd, s * qdd)
        return np.abs(tau).max(0) <= torque_limit

    ok = within(scale)
    low_s, high_s = np.zeros_like(scale), scale.copy()
    for _ in range(TORQUE_BISECTIONS):
        middle = (low_s + high_s) / 2.0
        inside = within(middle)
        low_s, high_s = np.where(inside, middle, low_s), np.where(inside, high_s, middle)
    scale = np.where(ok, scale, low_s) * (1.0 - EXCITATION_CHECK_MARGIN)
    return np.where(within(scale), scale, 0.0)


# ---------------------------------------------------------------------------------------------
# The whole arm's excitation: the rigid body's base regressor, as well conditioned as can be
# ---------------------------------------------------------------------------------------------

WHOLE_ARM_CANDIDATES = 24         # random designs tried
WHOLE_ARM_REFINEMENTS = 60        # then random perturbations of the best, kept when better
WHOLE_ARM_STEP = 0.3              # a perturbation's size, relative to the coefficients' rms
WHOLE_ARM_SAMPLES = 400           # samples of one period for the condition and the torque
CACHE_VERSION = 1
CRITERIA = ('d-optimal', 'condition')


def _algorithm() -> str:
    """Return a digest of the design's code: this module's source and the regressor's."""
    import hashlib
    import pathlib

    from arm_kinematics.identification import rigid_body as rb

    digest = hashlib.sha256()
    for source in (__file__, rb.__file__):
        digest.update(pathlib.Path(source).read_bytes())
    return digest.hexdigest()


def default_cache() -> str:
    """Return the directory designed excitations are kept in ($XDG_CACHE_HOME/arm_kinematics)."""
    import os

    root = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(root, 'arm_kinematics')


def whole_arm_excitation(model=None, *, seed: int = 0, harmonics: int = EXCITATION_HARMONICS,
                         base_frequency: float = EXCITATION_BASE_FREQUENCY,
                         start: Optional[Sequence[float]] = None,
                         acceleration_limit: float = EXCITATION_ACCELERATION_LIMIT,
                         margin: float = EXCITATION_MARGIN,
                         candidates: int = WHOLE_ARM_CANDIDATES,
                         refinements: int = WHOLE_ARM_REFINEMENTS,
                         criterion: str = 'd-optimal',
                         cache: Optional[str] = None) -> FourierExcitation:
    """
    Design one excitation of every joint at once for the rigid-body fit, deterministic.

    ``model``: the nominal arm's Pinocchio model (``rigid_body.arm_model()`` by default, or a
    URDF's), never a truth: its inertias and friction only bound the torque. Every design moves
    from rest at ``start`` (default: mid-range), stays within ``margin`` of each position range,
    velocity limit, ``acceleration_limit`` [rad/s^2] and effort limit (RNEA plus friction on
    WHOLE_ARM_SAMPLES samples of a period, then checked on EXCITATION_CHECK_SAMPLES). It is the
    best of ``candidates`` random designs, then of ``refinements`` perturbations of the best,
    by ``criterion`` over a period of the base regressor Y: 'condition', the condition number
    of Y with unit columns (Swevers), or 'd-optimal' (default), the largest det(Y^T Y), which
    rewards amplitude as well as balance: on the packaged arm at the issue's noise it predicts
    unseen motions better (wrist pitch 0.11-0.19 % of its torque RMS against 0.43-0.54 % for
    the best-conditioned design; the other joints alike or better; README). ``cache``: a
    directory where designs are kept by their inputs (designing takes about a second).
    """
    import hashlib
    import pathlib

    import pinocchio as pin

    from arm_kinematics.identification import rigid_body as rb

    if criterion not in CRITERIA:
        raise ValueError(f'criterion must be one of {", ".join(CRITERIA)}, got {criterion!r}')
    model = model or rb.arm_model()
    start, low, high = _band(np.array(model.lowerPositionLimit),
                             np.array(model.upperPositionLimit), start, margin)
    key = hashlib.sha256(repr((CACHE_VERSION, _algorithm(), rb.standard_names(model), str(model),
                               rb.model_parameters(model).tolist(), seed, harmonics,
                               base_frequency, start.tolist(), acceleration_limit, margin,
                               candidates, refinements, criterion)).encode()).hexdigest()[:16]
    path = pathlib.Path(cache) / f'excitation-{key}.npz' if cache else None
    if path is not None and path.exists():
        saved = np.load(path)
        return FourierExcitation(float(saved['base_frequency']), saved['offset'], saved['a'],
                                 saved['b'])
    regressor = rb.Regressor(model)
    base = rb.base_parameters(regressor)
    data = model.createData()
    joints = model.nv
    rng = np.random.default_rng(seed)
    harmonic = np.arange(1, harmonics + 1, dtype=float)
    omega = 2.0 * math.pi * base_frequency * harmonic
    t = np.linspace(0.0, 1.0 / base_frequency, WHOLE_ARM_SAMPLES, endpoint=False)
    effort = margin * np.array(model.effortLimit)
    velocity_limit = margin * np.array(model.velocityLimit)
    friction = np.array(model.damping), np.array(model.friction)

    def torque(design: FourierExcitation, times: np.ndarray) -> np.ndarray:
        q, qd, qdd = design.evaluate(times)
        return np.array([pin.rnea(model, data, *s) for s in zip(q, qd, qdd)]) + (
            friction[0] * qd + friction[1] * np.sign(qd))

    def scaled(a: np.ndarray, b: np.ndarray) -> Optional[FourierExcitation]:
        """Return the design's largest version within every limit, or None."""
        unit = FourierExcitation(base_frequency, start + (b / omega).sum(axis=1), a, b)
        scale = _kinematic_scale(unit, start, t, low, high, velocity_limit,
                                 acceleration_limit) * (1.0 - EXCITATION_CHECK_MARGIN)
        # The torques couple: shrink each joint over its effort limit, the others as far as
        # their own limits allow, until every joint is within its own.
        for _ in range(TORQUE_BISECTIONS):
            design = _scaled(unit, start, scale)
            over = np.abs(torque(design, t)).max(0) / effort
            if np.all(over <= 1.0):
                return design
            scale = scale * np.where(over > 1.0, 0.97 / np.sqrt(over), 1.0)
        return None

    def condition(design: Optional[FourierExcitation]) -> float:
        """Return the criterion to minimise (inf for no design)."""
        if design is None:
            return math.inf
        q, qd, qdd = design.evaluate(t)
        y = regressor(q, qd, qdd)[:, :, base.independent].reshape(-1, base.count)
        if criterion == 'd-optimal':
            sign, logdet = np.linalg.slogdet(y.T @ y)
            return -logdet if sign > 0 else math.inf
        norms = np.linalg.norm(y, axis=0)
        return float(np.linalg.cond(y / norms)) if np.all(norms > 0.0) else math.inf

    best, best_condition = None, math.inf
    for _ in range(candidates):
        a, b = _at_rest(*rng.standard_normal((2, joints, harmonics)))
        design = scaled(a, b)
        value = condition(design)
        if value < best_condition:
            best, best_condition, unit = design, value, (a, b)
    if best is None:
        raise ValueError('no excitation fits the limits: the start pose needs more torque to '
                         'hold than the effort limits allow')
    for _ in range(refinements):
        a, b = _at_rest(*(u + WHOLE_ARM_STEP * np.sqrt(np.mean(u ** 2))
                          * rng.standard_normal(u.shape) for u in unit))
        design = scaled(a, b)
        value = condition(design)
        if value < best_condition:
            best, best_condition, unit = design, value, (a, b)
    # Peaks between the coarse samples: shrink to the fine grid's (scaling keeps rest at 0).
    fine = np.linspace(0.0, 1.0 / base_frequency, EXCITATION_CHECK_SAMPLES, endpoint=False)
    ratio = _kinematic_scale(best, start, fine, low, high, velocity_limit, acceleration_limit)
    best = _scaled(best, start, np.minimum(ratio, 1.0) * (1.0 - EXCITATION_CHECK_MARGIN))
    for _ in range(TORQUE_BISECTIONS):
        peak = np.abs(torque(best, fine)).max(0)
        if np.all(peak <= effort):
            break
        best = _scaled(best, start, np.full(joints, 0.99))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, base_frequency=best.base_frequency, offset=best.offset, a=best.a,
                 b=best.b)
    return best
