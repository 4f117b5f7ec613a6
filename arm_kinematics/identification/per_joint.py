"""
System identification of each joint's I, B and G from logged motion (plain numpy, no ROS).

The model, per joint (:mod:`arm_kinematics.dynamics.per_joint`), is linear in its parameters::

    tau = I * qdd + B * qd + gc * cos(q) + gs * sin(q)  [+ Fc * sign(qd)]

Two estimators, both per joint, both returning a :class:`FitResult` (``to_dict()`` is the JSON
of ``arm-kinematics sysid fit --json``):

* :func:`fit_least_squares`, over any motion. The log is cut into segments at gaps (a step
  longer than ``gap_factor`` times the median step); each segment is fitted apart and nothing
  is differentiated across a gap. qdd is the zero-phase Savitzky-Golay second derivative of q
  (order SG_ORDER, window SG_WINDOW seconds, centred). That differentiator equals a low-pass g
  applied to the central second difference of q
  (:func:`~arm_kinematics.identification.filters.implied_smoother`), so the whole
  equation tau = Y theta, Y = :func:`~arm_kinematics.dynamics.regressor`, is filtered by g:
  tau, the velocity (the log's, or the central difference of q), cos q, sin q and sign qd
  alike. The filtered equation holds exactly (the differentiator's attenuation cancels, torque
  steps do no harm) and is kept at window centres every window / SG_OUTPUTS_PER_WINDOW
  samples; half a window at each segment end is dropped. Then (weighted) least squares, with
  the known noise power of the differentiated columns taken out of the normal equations (noise
  in qdd would otherwise bias I low); optionally a Huber M-estimate on the raw torque samples
  (robust=True: outliers are clipped before the filter spreads them). Standard errors:
  sigma^2 (Y^T W Y)^-1 when the residuals are white; the filtered residuals are correlated over
  a window, so with at least MIN_COVARIANCE_BLOCKS blocks of COVARIANCE_BLOCK_WINDOWS windows
  the covariance of the block sums (Y^T W Y)^-1 S (Y^T W Y)^-1 is used instead (``stderr_factor``
  is its ratio to the white-noise figure). 95 % intervals are estimate +- Z95 stderr. A
  parameter the data do not excite above its noise floor is not fitted: its value and stderr are
  NaN (None in JSON), ``identifiable`` is False and a warning names it. R^2 and rmse are of the
  filtered torque.
* :func:`fit_experiments`, doc/derivation.md's three experiments as it does them, from a log whose
  samples carry phase labels: ``hold`` (still: G = tau), ``velocity`` (constant speed: B =
  (tau - G(q)) / qd at steady state) and ``torque_step`` (a torque step from rest: I = T_I /
  qdd(0), T_I the torque beyond gravity and damping at the start, qdd(0) the initial
  acceleration of a quadratic fitted to q over ``initial_window`` seconds). The damping slows
  the joint within that window, so I comes out high by about B / I * initial_window / 2: the
  method's own bias.

:func:`fit_log` is the single entry point of the sysid node and the CLI; :class:`SampleWindow`
keeps live samples for :func:`fit_window`. Units: rad, rad/s, rad/s^2, N m, s.

Elsewhere: the differentiator, the segments, the noise level and the filling of dropped samples
(SG_*, GAP_FACTOR, ...) are in :mod:`arm_kinematics.identification.filters`; the Fourier
excitation (:func:`~arm_kinematics.identification.excitation.fourier_excitation`,
test/reference.py's ``excitation_log``) in
:mod:`arm_kinematics.identification.excitation`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Optional, Sequence

from arm_kinematics.core.config import finite_or_none
from arm_kinematics.dynamics.per_joint import PARAMETER_NAMES, regressor
from arm_kinematics.identification.filters import (
    fill_dropped_samples, filter_full, GAP_FACTOR, JITTER_TOLERANCE, MAD_SCALE, make_segment,
    MIN_DEGREES_OF_FREEDOM, noise_level, NOISE_SAMPLES, SG_ORDER, SG_WINDOW, split_segments)
from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np

# --- Least squares ----------------------------------------------------------------------------
Z95 = 1.959963984540054       # two-sided 95 % quantile of the normal distribution
COVARIANCE_BLOCK_WINDOWS = 4  # block length of the correlated-residual covariance [windows]
MIN_COVARIANCE_BLOCKS = 10    # fewer blocks than this: the white-noise covariance only
EXCITATION_SNR = 10.0         # a regressor column counts as excited above this x its noise floor
MIN_ACCELERATION_RMS = 1e-3   # ... and above this rms acceleration [rad/s^2]
MIN_VELOCITY_RMS = 1e-4       # ... rms velocity [rad/s]
MIN_GRAVITY_SPAN = 1e-2       # ... rms of sin(q - mean q) [rad]: below, gc and gs are inseparable
MIN_COULOMB_SHARE = 0.05      # Coulomb needs this share of samples moving each way
COLLINEARITY_LIMIT = 1e6      # condition number of the unit-scaled regressor beyond which a
#                               parameter is dropped as inseparable from the others
HUBER_K = 1.345               # Huber threshold [robust residual scales]
HUBER_MAX_ITERATIONS = 50
HUBER_TOLERANCE = 1e-2        # IRLS stops when no parameter moves more than this x stderr
# --- Experiments ------------------------------------------------------------------------------
PHASE_HOLD, PHASE_VELOCITY, PHASE_TORQUE_STEP = 'hold', 'velocity', 'torque_step'
INITIAL_WINDOW = 0.05         # quadratic fit of q after the torque step [s]
STEADY_FRACTION = 0.5         # the last half of each constant-velocity run is steady state
MIN_STEP_SAMPLES = 5          # fewest samples in the initial-acceleration window
WINDOW_ROUNDING = 1e-9        # relative slack on initial_window for float stamps

METHODS = ('ls', 'experiments')
CV_FOLDS = 5                  # contiguous folds of the cross-validated error
# Parameters that physics keeps >= 0, with their units: a fit below 0 gets a warning naming it.
NON_NEGATIVE = {'inertia': 'kg m^2', 'damping': 'N m s/rad', 'coulomb': 'N m'}
COUPLING_SPAN = 0.01          # [rad]: a joint spanning more moved (coupling_warning)
DEFAULT_WINDOW_SAMPLES = 120_000  # SampleWindow: 2 min at 1 kHz


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ParameterEstimate:
    """One parameter: value and standard error (NaN when not identifiable), 95 % interval."""

    value: float
    stderr: float
    identifiable: bool = True

    @property
    def interval(self) -> tuple[float, float]:
        """Return the 95 % interval, value -+ Z95 stderr."""
        return (self.value - Z95 * self.stderr, self.value + Z95 * self.stderr)

    def to_dict(self) -> dict:
        """Return value, stderr, ci95 and identifiable (non-finite numbers as None)."""
        return {'value': finite_or_none(self.value), 'stderr': finite_or_none(self.stderr),
                'ci95': [finite_or_none(v) for v in self.interval],
                'identifiable': self.identifiable}


@dataclasses.dataclass(frozen=True)
class JointFit:
    """
    The fit of one joint.

    parameters: PARAMETER_NAMES order (coulomb only when fitted). gravity_at: (q_mean [rad],
    G(q_mean) [N m], its stderr), the holding torque at the mean pose, identified even when gc
    and gs are not. r2 and rmse [N m] of the (filtered) torque; samples: log samples used;
    condition: condition number of the filtered regressor with every model column, unscaled
    (inf when a column is zero; NaN for the experiments). stderr_factor: the stderr over its
    white-noise value sigma^2 (Y^T W Y)^-1 (module docstring).
    """

    joint: str
    method: str
    parameters: dict
    gravity_at: tuple[float, float, float]
    r2: float
    rmse: float
    samples: int
    condition: float
    warnings: tuple[str, ...] = ()
    stderr_factor: float = 1.0
    cv_error: float = math.nan

    def __getitem__(self, name: str) -> ParameterEstimate:
        return self.parameters[name]

    def to_dict(self) -> dict:
        """Return the JSON schema of one joint (see the module docstring of the CLI)."""
        out = {name: estimate.to_dict() for name, estimate in self.parameters.items()}
        position, torque, stderr = self.gravity_at
        out.update(
            gravity_at={'position': finite_or_none(position), 'torque': finite_or_none(torque),
                        'stderr': finite_or_none(stderr)},
            r2=finite_or_none(self.r2), rmse=finite_or_none(self.rmse), samples=self.samples,
            condition=finite_or_none(self.condition),
            stderr_factor=finite_or_none(self.stderr_factor),
            cv_error=finite_or_none(self.cv_error), warnings=list(self.warnings))
        return out


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The fits of the joints, the settings used and warnings about the whole log."""

    method: str
    joints: tuple[JointFit, ...]
    settings: dict
    warnings: tuple[str, ...] = ()

    def __getitem__(self, joint: str) -> JointFit:
        for fit in self.joints:
            if fit.joint == joint:
                return fit
        raise KeyError(joint)

    def to_dict(self) -> dict:
        """Return method, settings, warnings and the joints' dicts by name (the JSON)."""
        return {'method': self.method, 'settings': dict(self.settings),
                'warnings': list(self.warnings),
                'joints': {fit.joint: fit.to_dict() for fit in self.joints}}


# ---------------------------------------------------------------------------------------------
# The filtered equation (its differentiator and segments: filters.py)
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass
class Prepared:
    """
    The filtered equation tau_f = Y_f theta of each joint, ready to fit, at n window centres.

    times, rows (n,): the centres' times [s] and log rows; q_mean (J,) [rad]: the circular mean
    pose the gravity columns are centred on; columns: per joint the filtered regressor (n, 4|5)
    of regressor(q - q_mean, qd, qdd, coulomb); tau (n, J): filtered torque [N m]; noise
    (J, 5): white-noise std of each filtered column; moving (J, 2): share of samples moving
    forward, backward (Coulomb only, else zeros).
    """

    log: JointLog
    joints: tuple[str, ...]
    index: list               # log column of each joint
    segments: list
    times: np.ndarray
    rows: np.ndarray
    q_mean: np.ndarray
    columns: list
    tau: np.ndarray
    noise: np.ndarray
    moving: np.ndarray
    window_samples: int
    dropped: int
    warnings: list

    @property
    def samples(self) -> int:
        """Return the log samples the filtered equations draw on (all segments)."""
        return sum(s.rows.stop - s.rows.start for s in self.segments)

    @property
    def step(self) -> int:
        """Return the decimation step of the longest-window segment [samples]."""
        return max(self.segments, key=lambda s: s.half).step

    def derivatives(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Return joint j's velocity [rad/s], SG acceleration [rad/s^2] (N,); NaN near ends."""
        log, column = self.log, self.index[j]
        velocity, acceleration = np.full(len(log), np.nan), np.full(len(log), np.nan)
        position = np.ascontiguousarray(log.position[:, column])
        for seg in self.segments:
            q = position[seg.rows]
            inner = slice(seg.rows.start + seg.half, seg.rows.stop - seg.half)
            acceleration[inner] = filter_full(q, seg.second)
            velocity[inner] = (filter_full(q, seg.first) if log.velocity is None
                               else log.velocity[inner, column])
        return velocity, acceleration


def prepare(log: JointLog, joints: Optional[Sequence[str]] = None, *, window: float = SG_WINDOW,
            order: int = SG_ORDER, gap_factor: float = GAP_FACTOR,
            coulomb: bool = False) -> Prepared:
    """
    Cut the log at gaps and build each joint's filtered equation (module docstring).

    LogError if no segment is long enough for the differentiator.
    """
    joints = tuple(joints or log.joint_names)
    index = [log.column(joint) for joint in joints]
    segments, warnings, dropped = [], [], 0
    for rows in split_segments(log.times, gap_factor):
        segment = make_segment(log.times[rows], rows, window, order)
        if segment is None:
            dropped += rows.stop - rows.start
            continue
        jitter = float(np.sqrt(np.mean((np.diff(log.times[rows]) / segment.dt - 1.0) ** 2)))
        if jitter > JITTER_TOLERANCE:
            warnings.append(f'sampling jitter {100 * jitter:.1f} % rms in the segment from '
                            f't = {log.times[rows.start]:.3f} s: the differentiator assumes '
                            'even steps')
        segments.append(segment)
    if not segments:
        raise LogError(f'too few samples to differentiate: no stretch between gaps holds a '
                       f'{window} s window and {MIN_DEGREES_OF_FREEDOM} more samples')
    gaps = len(split_segments(log.times, gap_factor)) - 1
    if dropped:
        warnings.append(f'{dropped} samples in stretches shorter than the differentiator '
                        'window were not used')
    if gaps:
        warnings.append(f'{gaps} gap(s) in the stream: fitted {len(segments)} segment(s), '
                        'not differentiated across')
    stride = max(1, len(log) // NOISE_SAMPLES)
    sample = log.position[::stride, index]
    q_mean = np.arctan2(np.sin(sample).mean(0), np.cos(sample).mean(0))
    data = Prepared(log, joints, index, segments, None, None, q_mean, [], None,
                    np.zeros((len(joints), 5)), np.zeros((len(joints), 2)),
                    max(2 * s.half + 1 for s in segments), dropped, warnings)
    data.rows = np.concatenate([s.centres for s in segments])
    data.times = log.times[data.rows]
    effort = np.ascontiguousarray(log.effort[:, index].T)
    data.tau = np.column_stack([np.concatenate([s.filtered(row[s.interior]) for s in segments])
                                for row in effort])
    for j in range(len(joints)):
        _joint_columns(data, j, coulomb)
    return data


def _joint_columns(data: Prepared, j: int, coulomb: bool) -> None:
    """Fill joint j's filtered columns, their noise levels and (Coulomb) motion shares."""
    log, column = data.log, data.index[j]
    position = np.ascontiguousarray(log.position[:, column])
    logged = None if log.velocity is None else np.ascontiguousarray(log.velocity[:, column])
    velocity = data.derivatives(j)[0] if coulomb else None
    parts, noise, weight = [], [], []
    for seg in data.segments:
        q = position[seg.rows]
        qdd = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / seg.dt ** 2
        q_noise = noise_level(q)
        edge = np.concatenate(([0.0], seg.smoother, [0.0]))
        from_q = (edge[:-2] - edge[2:]) / (2.0 * seg.dt)    # g on the central difference
        if logged is None:
            qd = (q[2:] - q[:-2]) / (2.0 * seg.dt)
            qd_noise = q_noise * np.linalg.norm(from_q)
        else:
            qd = logged[seg.interior]
            qd_noise = noise_level(logged[seg.rows]) * np.linalg.norm(seg.smoother)
        raw = regressor(q[1:-1] - data.q_mean[j], qd, qdd, coulomb).T.copy()
        if coulomb:     # the sign of the smooth velocity, where it is known
            smooth = velocity[seg.interior]
            raw[4] = np.where(np.isfinite(smooth), np.sign(smooth), raw[4])
        parts.append(np.column_stack([seg.filtered(row) for row in raw]))
        g_noise = q_noise * np.linalg.norm(seg.smoother)
        noise.append((q_noise * np.linalg.norm(seg.second), qd_noise, g_noise, g_noise, 0.0))
        weight.append(seg.rows.stop - seg.rows.start)
    data.columns.append(np.concatenate(parts))
    data.noise[j] = np.sqrt(np.average(np.array(noise) ** 2, axis=0, weights=weight))
    if coulomb:
        known = np.isfinite(velocity)
        floor = max(MIN_VELOCITY_RMS, EXCITATION_SNR * noise_level(velocity[known]))
        data.moving[j] = (np.mean(velocity[known] > floor), np.mean(velocity[known] < -floor))


# ---------------------------------------------------------------------------------------------
# Least squares
# ---------------------------------------------------------------------------------------------

# Internal columns: gravity in the basis cos(q - q_mean), sin(q - q_mean), whose parameters are
# G(q_mean) and G'(q_mean); they are rotated back to gc, gs.
_COLUMNS = ('inertia', 'damping', 'g_mean', 'g_slope', 'coulomb')


def fit_least_squares(log: JointLog, joints: Optional[Sequence[str]] = None, *,
                      coulomb: bool = False, robust: bool = False,
                      weights: Optional[np.ndarray] = None, window: float = SG_WINDOW,
                      order: int = SG_ORDER, gap_factor: float = GAP_FACTOR,
                      progress: Optional[Callable[[float], None]] = None) -> FitResult:
    """
    Fit every joint by least squares (module docstring).

    weights: per log sample (N,) or per sample and joint (N, J), e.g. inverse torque
    variances, taken at the window centres. robust: a Huber M-estimate on the raw torque
    samples (pseudo-observations: each raw residual from the full-rate model is clipped at
    HUBER_K robust scales and the filtered fit repeated), so spikes are caught before the
    filter spreads them. coulomb: fit Fc too. progress(fraction) is called per joint.
    """
    data = prepare(log, joints, window=window, order=order, gap_factor=gap_factor,
                   coulomb=coulomb)
    if weights is not None:
        weights = np.asarray(weights, dtype=float)
        if (weights.shape[0] != len(log) or not np.all(np.isfinite(weights))
                or (weights < 0).any()):
            raise ValueError(f'weights must be finite, >= 0, with {len(log)} rows')
        weights = weights[data.rows]
    fits = []
    for j, joint in enumerate(data.joints):
        w = None if weights is None else (weights if weights.ndim == 1 else weights[:, j])
        fits.append(_fit_joint(joint, data, j, coulomb, robust, w))
        if progress:
            progress((j + 1) / len(data.joints))
    settings = _settings(data, window, order, gap_factor, coulomb=coulomb, robust=robust,
                         weighted=weights is not None)
    return FitResult('ls', tuple(fits), settings, tuple(data.warnings))


def _settings(data: Prepared, window: float, order: int, gap_factor: float, **extra) -> dict:
    return dict(window=window, order=order, window_samples=data.window_samples,
                decimation=data.step, gap_factor=gap_factor, segments=len(data.segments),
                equations=len(data.times), dropped=data.dropped, **extra)


def _fit_joint(joint: str, data: Prepared, j: int, coulomb: bool, robust: bool,
               weights: Optional[np.ndarray]) -> JointFit:
    columns, tau, q_mean = data.columns[j], data.tau[:, j], float(data.q_mean[j])
    names = _COLUMNS[:columns.shape[1]]
    w = np.ones(len(tau)) if weights is None else weights
    keep, warnings = _excited(columns, data, j, coulomb, q_mean)
    gram = columns.T @ (columns * w[:, None])
    condition = _condition(gram)
    keep, collinear = _separable(gram, keep, names)
    warnings += collinear
    chosen = [k for k in range(len(names)) if keep[k]]
    if len(tau) < len(chosen) + MIN_DEGREES_OF_FREEDOM:
        raise LogError(f'too few samples to fit {joint}: {len(tau)} window centres')
    block = max(1, data.window_samples // data.step)
    noise = data.noise[j, chosen] ** 2
    if not _solvable(columns[:, chosen], w, noise):
        raise LogError(f'not enough excitation on {joint} to fit '
                       f'{", ".join(_public(names[k]) for k in chosen)} apart from its noise')
    theta, cov, residual, factor = _solve(columns[:, chosen], tau, w, block, noise)
    if robust:
        theta, cov, residual, factor, clipped = _huber(data, j, chosen, theta, w, block, noise)
        warnings.append(f'robust: {clipped} raw torque samples beyond {HUBER_K} robust scales '
                        'clipped (Huber)')
    estimates = {name: (math.nan, math.nan) for name in names}
    for k, index in enumerate(chosen):
        estimates[names[index]] = (theta[k], math.sqrt(cov[k, k]))
    parameters = _physical(estimates, cov, chosen, names, q_mean)
    g_mean, g_stderr = estimates['g_mean']
    spread = np.sum(w * (tau - np.average(tau, weights=w)) ** 2)
    r2 = 1.0 - np.sum(w * residual ** 2) / spread if spread > 0.0 else math.nan
    return JointFit(joint, 'ls', parameters, (q_mean, g_mean, g_stderr), float(r2),
                    float(np.sqrt(np.mean(residual ** 2))), data.samples, condition,
                    tuple(warnings), factor,
                    _cross_validated(columns[:, chosen], tau, w, block, noise))


def _cross_validated(columns: np.ndarray, tau: np.ndarray, w: np.ndarray, block: int,
                     noise: np.ndarray) -> float:
    """
    RMSE of the filtered torque predicted on held-out stretches, over its RMS (NaN if short).

    CV_FOLDS contiguous folds; each is predicted by a fit of the rest less a window's guard
    each side (the filtered rows are correlated over a window). A model that holds has about
    the noise's share; one that cannot hold the arm (coupling) much more, however tight its
    intervals.
    """
    n, p = columns.shape
    if n < CV_FOLDS * (p + MIN_DEGREES_OF_FREEDOM + 2 * block):
        return math.nan
    bounds = np.linspace(0, n, CV_FOLDS + 1).astype(int)
    errors = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        train = np.ones(n, dtype=bool)
        train[max(0, a - block):min(n, b + block)] = False
        if not _solvable(columns[train], w[train], noise):
            return math.nan     # the excitation lies in the held-out stretch: nothing to check
        theta = _solve(columns[train], tau[train], w[train], block, noise)[0]
        errors.append(tau[a:b] - columns[a:b] @ theta)
    rms = math.sqrt(float(np.mean(tau ** 2)))
    return math.sqrt(float(np.mean(np.concatenate(errors) ** 2))) / rms if rms else math.nan


def _huber(data: Prepared, j: int, chosen: list, theta: np.ndarray, w: np.ndarray,
           block: int, noise: np.ndarray):
    """Iterate: clip the raw residuals at HUBER_K robust scales, refit the filtered equation."""
    log, column = data.log, data.index[j]
    velocity, acceleration = data.derivatives(j)
    q, tau = log.position[:, column], log.effort[:, column]
    raw = regressor(q - data.q_mean[j], velocity, acceleration,
                    data.columns[j].shape[1] == 5)[:, chosen]
    known = np.all(np.isfinite(raw), axis=1)
    clipped = 0
    for _ in range(HUBER_MAX_ITERATIONS):
        predicted = raw[known] @ theta
        residual = tau[known] - predicted
        spread = MAD_SCALE * np.median(np.abs(residual - np.median(residual)))
        limit = HUBER_K * max(spread, np.finfo(float).tiny)
        pseudo = tau.copy()
        pseudo[known] = predicted + np.clip(residual, -limit, limit)
        clipped = int(np.sum(np.abs(residual) > limit))
        filtered = np.concatenate([s.filtered(pseudo[s.interior]) for s in data.segments])
        previous = theta
        theta, cov, fitted_residual, factor = _solve(data.columns[j][:, chosen], filtered, w,
                                                     block, noise)
        moved = np.abs(theta - previous) / np.maximum(np.sqrt(np.diag(cov)), np.finfo(float).tiny)
        if np.max(moved) <= HUBER_TOLERANCE:
            break
    return theta, cov, fitted_residual, factor, clipped


def _excited(columns: np.ndarray, data: Prepared, j: int, coulomb: bool,
             q_mean: float) -> tuple[list[bool], list[str]]:
    """Per column: is it excited above its noise floor? Warnings name the ones that are not."""
    rms = np.sqrt(np.mean(columns ** 2, axis=0))
    floors = [max(minimum, EXCITATION_SNR * noise) for minimum, noise in zip(
        (MIN_ACCELERATION_RMS, MIN_VELOCITY_RMS, 0.0, MIN_GRAVITY_SPAN), data.noise[j])]
    keep = [bool(rms[k] > floors[k]) for k in range(4)]
    warnings = []
    if not keep[0]:
        warnings.append(f'inertia: not identifiable, the joint hardly accelerates (rms '
                        f'{rms[0]:.3g} rad/s^2, needs > {floors[0]:.3g})')
    if not keep[1]:
        warnings.append(f'damping: not identifiable, the joint hardly moves (rms velocity '
                        f'{rms[1]:.3g} rad/s, needs > {floors[1]:.3g})')
    if not keep[3]:
        warnings.append(f'gravity_cos, gravity_sin: not identifiable, the joint stays within '
                        f'{rms[3]:.3g} rad rms of q = {q_mean:.4g} rad; only the holding torque '
                        'there (gravity_at) is')
    if coulomb:
        share = float(data.moving[j].min())
        keep.append(bool(keep[1] and share >= MIN_COULOMB_SHARE))
        if not keep[4]:
            warnings.append(f'coulomb: not identifiable, the joint moves one way in '
                            f'{100 * share:.0f} % of the samples (needs >= '
                            f'{100 * MIN_COULOMB_SHARE:.0f} % each way)')
    return keep, warnings


def _condition(gram: np.ndarray) -> float:
    eigenvalues = np.linalg.eigvalsh(gram)
    if eigenvalues[0] <= eigenvalues[-1] * 1e-300 or eigenvalues[-1] <= 0.0:
        return math.inf
    return float(math.sqrt(eigenvalues[-1] / eigenvalues[0]))


def _separable(gram: np.ndarray, keep: list[bool], names: Sequence[str]):
    """Drop, one at a time, the parameter most involved in a near-collinearity."""
    keep, warnings = list(keep), []
    while sum(keep) > 1:
        chosen = [k for k in range(len(keep)) if keep[k]]
        sub = gram[np.ix_(chosen, chosen)]
        scale = np.sqrt(np.diag(sub))
        eigenvalues, vectors = np.linalg.eigh(sub / np.outer(scale, scale))
        if eigenvalues[0] > eigenvalues[-1] / COLLINEARITY_LIMIT ** 2:
            break
        worst = chosen[int(np.argmax(np.abs(vectors[:, 0])))]
        partners = [_public(names[chosen[i]]) for i in np.flatnonzero(np.abs(vectors[:, 0]) > 0.1)
                    if chosen[i] != worst]
        keep[worst] = False
        warnings.append(f'{_public(names[worst])}: not identifiable, the data cannot separate '
                        f'it from {", ".join(partners) or "the others"}')
    return keep, warnings


def _public(name: str) -> str:
    return {'g_mean': 'gravity_at', 'g_slope': 'gravity_cos, gravity_sin'}.get(name, name)


def _solvable(columns: np.ndarray, w: np.ndarray, noise: np.ndarray) -> bool:
    """
    Return whether :func:`_solve` has a unique answer on these rows.

    A column of zeros has none, nor normal equations that the noise correction leaves not
    positive definite: numpy would answer NaN and infinities with RuntimeWarnings, or raise
    "Singular matrix".
    """
    square = np.einsum('ij,ij,i->j', columns, columns, w)
    if len(w) <= columns.shape[1] or not np.all(square > 0.0):
        return False
    scaled = columns / np.sqrt(square)
    gram = scaled.T @ (scaled * w[:, None]) - np.diag(noise / square * w.sum())
    eigenvalues = np.linalg.eigvalsh(gram)
    return bool(eigenvalues[0] > eigenvalues[-1] * np.finfo(float).eps * len(gram))


def _solve(columns: np.ndarray, tau: np.ndarray, w: np.ndarray, block: int,
           noise: Optional[np.ndarray] = None):
    """
    Weighted LS on unit-scaled columns: parameters, covariance, residual, stderr factor.

    noise: (p,) variance of each column's white noise (qd, qdd differentiated from a noisy q),
    taken out of the normal equations: it would otherwise bias its parameter toward 0. block:
    samples over which residuals may be correlated (one differentiator window).
    """
    scale = np.sqrt(np.einsum('ij,ij,i->j', columns, columns, w))
    noise = np.zeros(columns.shape[1]) if noise is None else noise / scale ** 2
    scaled = columns / scale
    gram = scaled.T @ (scaled * w[:, None]) - np.diag(noise * w.sum())
    theta = np.linalg.solve(gram, scaled.T @ (w * tau))
    residual = tau - scaled @ theta
    n, p = scaled.shape
    inverse = np.linalg.inv(gram)
    white = inverse * (np.sum(w * residual ** 2) / (n - p))
    cov, factor = white, 1.0
    length = COVARIANCE_BLOCK_WINDOWS * block
    if n // length >= MIN_COVARIANCE_BLOCKS:
        sums = np.add.reduceat(scaled * (w * residual)[:, None], np.arange(0, n, length), axis=0)
        cov = inverse @ (sums.T @ sums) @ inverse * (n / (n - p))
        ratio = np.diag(cov) / np.maximum(np.diag(white), np.finfo(float).tiny)
        factor = float(np.sqrt(np.max(ratio))) if np.any(np.diag(white) > 0) else math.nan
    return theta / scale, cov / np.outer(scale, scale), residual, factor


def _physical(estimates: dict, cov: np.ndarray, chosen: list, names: Sequence[str],
              q_mean: float) -> dict:
    """Rotate (G(q_mean), G'(q_mean)) back to (gc, gs), with their standard errors."""
    c, s = math.cos(q_mean), math.sin(q_mean)
    g_mean, _ = estimates['g_mean']
    g_slope, _ = estimates['g_slope']
    fitted = [names[k] for k in chosen]
    if 'g_slope' in fitted and 'g_mean' in fitted:
        rows = [chosen.index(names.index('g_mean')), chosen.index(names.index('g_slope'))]
        rotation = np.array([[c, -s], [s, c]])
        g = rotation @ np.array([g_mean, g_slope])
        g_stderr = np.sqrt(np.diag(rotation @ cov[np.ix_(rows, rows)] @ rotation.T))
        gravity = {'gravity_cos': (g[0], g_stderr[0]), 'gravity_sin': (g[1], g_stderr[1])}
    else:
        gravity = {'gravity_cos': (math.nan, math.nan), 'gravity_sin': (math.nan, math.nan)}
    out = {}
    for name in PARAMETER_NAMES:
        if name in gravity:
            value, stderr = gravity[name]
        elif name in estimates:
            value, stderr = estimates[name]
        else:
            continue
        out[name] = ParameterEstimate(float(value), float(stderr), math.isfinite(value))
    return out


# ---------------------------------------------------------------------------------------------
# doc/derivation.md's three experiments
# ---------------------------------------------------------------------------------------------

def fit_experiments(log: JointLog, joints: Optional[Sequence[str]] = None, *,
                    initial_window: float = INITIAL_WINDOW,
                    steady_fraction: float = STEADY_FRACTION, window: float = SG_WINDOW,
                    order: int = SG_ORDER, gap_factor: float = GAP_FACTOR,
                    progress: Optional[Callable[[float], None]] = None) -> FitResult:
    """
    Fit every joint by doc/derivation.md's experiments (module docstring) from phase labels.

    The log needs samples labelled PHASE_HOLD, PHASE_VELOCITY and PHASE_TORQUE_STEP, all joints
    doing the experiments at once (the model is per joint): hold still (one pose as in the
    derivation, or several, which separates gc from gs); run at a constant velocity; from rest,
    apply the torque that holds the joint plus a constant T_I. r2 and rmse are of the fitted
    model's torque over the whole log.
    """
    log = log.select(joints or log.joint_names)
    if log.phase is None:
        raise LogError('the experiments need phase labels (hold, velocity, torque_step); '
                       'the log has none')
    for phase in (PHASE_HOLD, PHASE_VELOCITY, PHASE_TORQUE_STEP):
        if not np.any(log.phase == phase):
            raise LogError(f'the experiments need {phase!r} samples; the log has none')
    data = prepare(log, window=window, order=order, gap_factor=gap_factor)
    fits = []
    for j, joint in enumerate(log.joint_names):
        fits.append(_experiments_joint(joint, log, data, j, initial_window, steady_fraction))
        if progress:
            progress((j + 1) / len(log.joint_names))
    settings = _settings(data, window, order, gap_factor, initial_window=initial_window,
                         steady_fraction=steady_fraction)
    return FitResult('experiments', tuple(fits), settings, tuple(data.warnings))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in mask."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _hold_gravity(q: np.ndarray, tau: np.ndarray, q_noise: float, warnings: list):
    """G from the hold samples: (q_hold, G(q_hold), its stderr, gc, gs, their stderrs)."""
    q_hold = math.atan2(np.mean(np.sin(q)), np.mean(np.cos(q)))
    c, s = math.cos(q_hold), math.sin(q_hold)
    columns = np.column_stack((np.cos(q - q_hold), np.sin(q - q_hold)))
    if np.sqrt(np.mean(columns[:, 1] ** 2)) > max(MIN_GRAVITY_SPAN, EXCITATION_SNR * q_noise):
        theta, cov, _, _ = _solve(columns, tau, np.ones(len(tau)), len(tau))
        rotation = np.array([[c, -s], [s, c]])
        g, g_cov = rotation @ theta, rotation @ cov @ rotation.T
        return q_hold, theta[0], math.sqrt(cov[0, 0]), g, np.sqrt(np.diag(g_cov))
    g_hold = float(np.mean(tau))
    stderr = float(np.std(tau, ddof=1) / math.sqrt(len(tau)))
    warnings.append(f'gravity_cos, gravity_sin: one hold pose (q = {q_hold:.4g} rad), so G(q) '
                    "is taken as G_hold cos(q - q_hold), the hold pose being gravity's "
                    "maximum (the derivation's horizontal pose)")
    return (q_hold, g_hold, stderr, np.array([g_hold * c, g_hold * s]),
            np.array([stderr * abs(c), stderr * abs(s)]))


def _experiments_joint(joint: str, log: JointLog, data: Prepared, j: int,
                       initial_window: float, steady_fraction: float) -> JointFit:
    warnings: list[str] = []
    q, tau = log.position[:, j], log.effort[:, j]
    hold = log.phase == PHASE_HOLD
    q_hold, g_hold, g_stderr, g, g_se = _hold_gravity(
        q[hold], tau[hold], noise_level(q[hold]), warnings)

    def gravity(angle: np.ndarray) -> np.ndarray:
        return g[0] * np.cos(angle) + g[1] * np.sin(angle)

    # Constant velocity: B = (tau - G(q)) / qd at steady state (least squares through 0).
    rows = np.concatenate([np.arange(b - int(steady_fraction * (b - a)), b)
                           for a, b in _runs(log.phase == PHASE_VELOCITY)])
    velocity = data.derivatives(j)[0]
    rows = rows[np.isfinite(velocity[rows])]
    qd = velocity[rows]
    excess = tau[rows] - gravity(q[rows])
    floor = max(MIN_VELOCITY_RMS, EXCITATION_SNR * noise_level(velocity[np.isfinite(velocity)]))
    damping, damping_se = math.nan, math.nan
    if len(rows) > 1 and np.sqrt(np.mean(qd ** 2)) > floor:
        damping = float(qd @ excess / (qd @ qd))
        spread = np.sum((excess - damping * qd) ** 2) / (len(rows) - 1)
        damping_se = float(math.sqrt(spread / (qd @ qd)))
    else:
        warnings.append(f'damping: not identifiable, no steady motion in the velocity phase '
                        f'(rms velocity needs > {floor:.3g} rad/s)')
    # Torque step from rest: I = T_I / qdd(0), qdd(0) from a quadratic over initial_window.
    inertia, inertia_se, used = _step_inertia(
        log, j, gravity, damping, initial_window,
        (noise_level(q[hold]), noise_level(tau[hold])), warnings)
    parameters = {
        'inertia': ParameterEstimate(inertia, inertia_se, math.isfinite(inertia)),
        'damping': ParameterEstimate(damping, damping_se, math.isfinite(damping)),
        'gravity_cos': ParameterEstimate(float(g[0]), float(g_se[0])),
        'gravity_sin': ParameterEstimate(float(g[1]), float(g_se[1])),
    }
    # The fitted model on the whole log's filtered equation, in its rotated gravity basis.
    c, s = math.cos(data.q_mean[j]), math.sin(data.q_mean[j])
    theta = np.array([inertia, damping, g[0] * c + g[1] * s, g[1] * c - g[0] * s])
    residual = data.tau[:, j] - data.columns[j][:, :4] @ theta
    spread = np.sum((data.tau[:, j] - data.tau[:, j].mean()) ** 2)
    return JointFit(joint, 'experiments', parameters, (q_hold, g_hold, g_stderr),
                    float(1.0 - np.sum(residual ** 2) / spread),
                    float(np.sqrt(np.mean(residual ** 2))),
                    int(hold.sum() + len(rows) + used), math.nan, tuple(warnings))


def _step_inertia(log: JointLog, j: int, gravity: Callable, damping: float,
                  initial_window: float, hold_noise: tuple[float, float],
                  warnings: list) -> tuple[float, float, int]:
    """
    I = T_I / qdd(0) of each torque step, inverse-variance weighted: (I, its stderr, samples).

    qdd(0) is twice the s^2 coefficient of a quadratic in q over initial_window [s] from the
    step's first sample. The noise behind the stderr is the hold's (position, torque: many
    samples), or the steps' pooled residual when that is larger (a misfit of the quadratic): a
    window has only a few samples, too few to measure its own noise.
    """
    steps = []
    for start, stop in _runs(log.phase == PHASE_TORQUE_STEP):
        elapsed = log.times[start:stop] - log.times[start]
        # Stamps are float sums: a sample at exactly initial_window stays in the window.
        rows = np.arange(start, stop)[elapsed <= initial_window * (1.0 + WINDOW_ROUNDING)]
        if len(rows) < MIN_STEP_SAMPLES:
            warnings.append(f'inertia: a torque step at t = {log.times[start]:.3f} s has '
                            f'{len(rows)} samples in {initial_window} s, fewer than '
                            f'{MIN_STEP_SAMPLES}; skipped')
            continue
        s = elapsed[:len(rows)]
        basis = np.column_stack((np.ones_like(s), s, s ** 2))
        coefficients, *_ = np.linalg.lstsq(basis, log.position[rows, j], rcond=None)
        residual = log.position[rows, j] - basis @ coefficients
        beyond = log.effort[rows, j] - gravity(log.position[rows, j])
        steps.append((log.times[start], rows, basis, coefficients, residual, beyond))
    if not steps:
        warnings.append('inertia: not identifiable, no usable torque step')
        return math.nan, math.nan, 0
    q_noise, tau_noise = hold_noise
    q_var = max(q_noise ** 2, sum(r @ r for *_, r, _ in steps)
                / max(sum(len(r) - 3 for *_, r, _ in steps), 1))
    tau_var = max(tau_noise ** 2, sum(np.sum((b - b.mean()) ** 2) for *_, b in steps)
                  / max(sum(len(b) - 1 for *_, b in steps), 1))
    estimates, variances, used = [], [], 0
    for begin, rows, basis, coefficients, _, beyond in steps:
        accel = 2.0 * coefficients[2]
        accel_var = 4.0 * q_var * np.linalg.inv(basis.T @ basis)[2, 2]
        torque = float(np.mean(beyond) - (damping if math.isfinite(damping) else 0.0)
                       * coefficients[1])
        if abs(accel) <= Z95 * math.sqrt(accel_var) or accel_var == 0.0 and accel == 0.0:
            warnings.append(f'inertia: the torque step at t = {begin:.3f} s does '
                            'not accelerate the joint measurably; skipped')
            continue
        estimates.append(torque / accel)
        variances.append(estimates[-1] ** 2 * (tau_var / len(rows) / torque ** 2
                                               + accel_var / accel ** 2))
        used += len(rows)
    if not estimates:
        warnings.append('inertia: not identifiable, no usable torque step')
        return math.nan, math.nan, used
    weights = 1.0 / np.maximum(np.array(variances), np.finfo(float).tiny)
    return (float(np.sum(weights * estimates) / weights.sum()),
            float(math.sqrt(1.0 / weights.sum())), used)


def torque_prediction(result: FitResult, log: JointLog) -> tuple[np.ndarray, ...]:
    """
    Return times [s] (n,), measured and predicted torque [N m] (n, J) of the fitted joints.

    Both through the fit's filter, at its window centres (the equation the fit solved), for
    plots. A parameter that was not identifiable contributes nothing, except that the holding
    torque gravity_at stands in for unidentifiable gravity.
    """
    joints = [fit.joint for fit in result.joints]
    coulomb = any('coulomb' in fit.parameters for fit in result.joints)
    settings = result.settings
    data = prepare(log, joints, window=settings['window'], order=settings['order'],
                   gap_factor=settings['gap_factor'], coulomb=coulomb)
    predicted = np.zeros_like(data.tau)
    for j, fit in enumerate(result.joints):
        c, s = math.cos(data.q_mean[j]), math.sin(data.q_mean[j])
        gc, gs = fit['gravity_cos'].value, fit['gravity_sin'].value
        if math.isfinite(gc) and math.isfinite(gs):
            gravity = [gc * c + gs * s, gs * c - gc * s]
        else:
            gravity = [fit.gravity_at[1], 0.0]
        theta = [fit['inertia'].value, fit['damping'].value] + gravity
        if coulomb:
            theta.append(fit['coulomb'].value if 'coulomb' in fit.parameters else 0.0)
        predicted[:, j] = data.columns[j] @ np.nan_to_num(np.array(theta))
    return data.times, data.tau, predicted


# ---------------------------------------------------------------------------------------------
# The entry point of the node and the CLI, and the live window
# ---------------------------------------------------------------------------------------------

def fit_log(log: JointLog, method: str = 'ls', joints: Optional[Sequence[str]] = None, *,
            coulomb: bool = False, robust: bool = False, weights: Optional[np.ndarray] = None,
            window: float = SG_WINDOW, order: int = SG_ORDER, gap_factor: float = GAP_FACTOR,
            initial_window: float = INITIAL_WINDOW,
            progress: Optional[Callable[[float], None]] = None) -> FitResult:
    """
    Fit a log by ``method`` 'ls' (:func:`fit_least_squares`) or 'experiments'.

    Dropped samples (runs of up to MAX_FILLED_SAMPLES) are filled first by
    :func:`~arm_kinematics.identification.filters.fill_dropped_samples`; longer gaps split the
    log. Raises LogError when the log cannot support a fit, ValueError on bad options.
    """
    log = fill_dropped_samples(log)
    if method == 'ls':
        result = fit_least_squares(log, joints, coulomb=coulomb, robust=robust,
                                   weights=weights, window=window, order=order,
                                   gap_factor=gap_factor, progress=progress)
    elif method == 'experiments':
        if coulomb or robust or weights is not None:
            raise ValueError('coulomb, robust and weights apply to method ls only')
        result = fit_experiments(log, joints, initial_window=initial_window, window=window,
                                 order=order, gap_factor=gap_factor, progress=progress)
    else:
        raise ValueError(f'unknown method {method!r} (use one of {", ".join(METHODS)})')
    result = dataclasses.replace(result, joints=tuple(
        dataclasses.replace(fit, warnings=fit.warnings + tuple(implausible(fit).values()))
        for fit in result.joints))
    warning = coupling_warning(log, [fit.joint for fit in result.joints])
    if warning:
        result = dataclasses.replace(result, warnings=result.warnings + (warning,))
    return result


def implausible(fit: JointFit) -> dict[str, str]:
    """
    Return {parameter: warning} for each estimate outside physics (a negative inertia, ...).

    Each warning names the joint and the value; the estimate is kept as fitted (its interval
    says how sure it is), the warning says not to use it as it is.
    """
    found = {}
    for name, unit in NON_NEGATIVE.items():
        estimate = fit.parameters.get(name)
        if estimate is not None and estimate.value < 0.0:
            found[name] = (f'{name}: {fit.joint} {estimate.value:.3g} {unit} is negative, '
                           f'outside physics (stderr {estimate.stderr:.2g}): more excitation '
                           'needed')
    return found


def coupling_warning(log: JointLog, fitted: Sequence[str]) -> Optional[str]:
    """
    Return the warning that other joints moved while ``fitted`` were fitted, or None.

    A joint moved when its position spans more than COUPLING_SPAN. On a real arm (a coupled
    rigid body) their motion puts torques on each fitted joint that the per-joint model does
    not have: they count as error, the intervals do not show it, the cv_error does.
    """
    moved = [name for name, column in zip(log.joint_names, log.position.T)
             if float(np.ptp(column)) > COUPLING_SPAN]
    if not any(set(moved) - {joint} for joint in fitted):
        return None
    return (f'coupling: {", ".join(moved)} moved during the fit; the per-joint model takes '
            "each joint alone, so the torques one joint's motion puts on another (a rigid "
            "arm's coupling) count as error its intervals do not show: compare each joint's "
            'cv_error, or fit --model rigid-body')


class SampleWindow:
    """
    The latest ``max_samples`` live samples (a ring buffer), to fit while they come.

    append() takes one sample: time [s], position [rad], effort [N m], velocity [rad/s] or
    None, each (J,) in joint_names order. A sample not newer than the last one, or holding a
    non-finite value, is refused (append returns False and ``refused`` counts it).
    """

    def __init__(self, joint_names: Sequence[str],
                 max_samples: int = DEFAULT_WINDOW_SAMPLES) -> None:
        if max_samples < 1:
            raise ValueError(f'max_samples must be >= 1, got {max_samples}')
        self.joint_names = tuple(joint_names)
        self.max_samples = int(max_samples)
        width = (self.max_samples, len(self.joint_names))
        self._times = np.zeros(self.max_samples)
        self._position, self._velocity, self._effort = (np.zeros(width) for _ in range(3))
        self._has_velocity = np.zeros(self.max_samples, dtype=bool)
        self._next = 0
        self._count = 0
        self.refused = 0

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        """Forget every sample."""
        self._next = self._count = 0

    def append(self, time: float, position: Sequence[float], effort: Sequence[float],
               velocity: Optional[Sequence[float]] = None) -> bool:
        """Add one sample; return False (and count it refused) when it is not usable."""
        values = [np.asarray(v, dtype=float) for v in (position, effort)]
        if velocity is not None:
            values.append(np.asarray(velocity, dtype=float))
        last = self._times[self._next - 1] if self._count else -math.inf
        width = (len(self.joint_names),)
        # math.isfinite on a list: a few times cheaper than np.isfinite on 5 values
        if (not math.isfinite(time) or time <= last
                or any(v.shape != width or not all(map(math.isfinite, v.tolist()))
                       for v in values)):
            self.refused += 1
            return False
        i = self._next
        self._times[i], self._position[i], self._effort[i] = time, values[0], values[1]
        self._has_velocity[i] = velocity is not None
        if velocity is not None:
            self._velocity[i] = values[2]
        self._next = (i + 1) % self.max_samples
        self._count = min(self._count + 1, self.max_samples)
        return True

    def log(self) -> JointLog:
        """Return the samples, oldest first, as a JointLog (velocity only if every one has it)."""
        order = np.arange(self._next - self._count, self._next) % self.max_samples
        velocity = self._velocity[order] if self._has_velocity[order].all() else None
        return JointLog(self._times[order], self.joint_names, self._position[order], velocity,
                        self._effort[order])


def fit_window(window: SampleWindow, method: str = 'ls', **options) -> FitResult:
    """Fit the samples in a SampleWindow now (options of :func:`fit_log`)."""
    return fit_log(window.log(), method, **options)
