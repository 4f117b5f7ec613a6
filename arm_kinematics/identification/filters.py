"""
The differentiator and the segments of the identification (plain numpy, no ROS).

A log is cut into segments at gaps (:func:`split_segments`: a time step longer than GAP_FACTOR
median steps); each :class:`Segment` (:func:`make_segment`) carries its step dt [s] and the
zero-phase Savitzky-Golay kernels (:func:`savgol_kernel`, order SG_ORDER, window SG_WINDOW [s])
of q's first and second derivative, and the low-pass g the second-derivative kernel applies to
the central second difference (:func:`implied_smoother`). :func:`filter_decimate` and
:func:`filter_full` apply a kernel; :func:`noise_level` is the white-noise level of a smooth
signal; :func:`fill_dropped_samples` puts short runs of dropped samples back. Units: s, rad
(rad/s, rad/s^2 for the derivatives).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

from arm_kinematics.logs.joint_log import JointLog
import numpy as np

SG_ORDER = 4                  # Savitzky-Golay polynomial order (qdd exact up to degree 5)
SG_WINDOW = 0.2               # Savitzky-Golay window [s]: at 1 kHz 201 samples; it attenuates
#                               qdd by 1.3e-5 at 0.5 Hz, 2e-4 at 1 Hz (keep the excitation lower)
SG_MIN_SAMPLES = 7            # fewest samples in a window, whatever the rate
SG_OUTPUTS_PER_WINDOW = 16     # the filtered equation is kept every window / 16 samples
GAP_FACTOR = 3.0              # a time step over this many median steps is a gap
JITTER_TOLERANCE = 0.01       # warn above this rms deviation of the steps from the median step
MIN_DEGREES_OF_FREEDOM = 10   # samples beyond the parameter count needed to fit
MAD_SCALE = 1.482602218505602  # median absolute deviation -> standard deviation (normal)
NOISE_DIFFERENCE_ORDER = 3    # noise of q, qd estimated from third differences (MAD)
NOISE_SAMPLES = 100_000       # ... of at most this many samples
# Runs of at most this many dropped samples are filled by interpolation before fitting; a
# longer run is a gap (the log is cut there).
MAX_FILLED_SAMPLES = 4


# numpy, not scipy.signal.savgol_coeffs: scipy (1.17) agrees to only 3e-10 of the largest
# weight at the 1 kHz window (201 samples, order 4, second derivative), 6e-7 at 1001, where
# this pinv is within 7e-12 and 1e-9 of the exact rational weights; and it takes 2-3x longer.
def savgol_kernel(half_width: int, order: int, derivative: int, dt: float) -> np.ndarray:
    """
    Savitzky-Golay weights (2 half_width + 1,) of the derivative at the window centre.

    Applied as ``sum(weights * x[i - half_width : i + half_width + 1])`` on samples dt [s]
    apart: the derivative-th derivative at sample i of the least-squares polynomial of order
    ``order`` through the window.
    """
    offsets = np.arange(-half_width, half_width + 1, dtype=float)
    vander = np.vander(offsets, order + 1, increasing=True)
    return math.factorial(derivative) * np.linalg.pinv(vander)[derivative] / dt ** derivative


def implied_smoother(second_derivative: np.ndarray, dt: float) -> np.ndarray:
    """
    Return the low-pass g (K - 2,) that the second-derivative weights c (K,) apply to qdd.

    ``c . q[i-m : i+m+1] == g . ddq[i-m+1 : i+m]`` exactly, ddq the central second difference
    (q[k+1] - 2 q[k] + q[k-1]) / dt^2: c is g's second difference, so g is c summed twice
    (c annihilates constants and lines). sum(g) = 1.
    """
    g = np.cumsum(np.cumsum(second_derivative)) * dt ** 2
    g = g[:-2]
    return (g + g[::-1]) / 2.0


def filter_decimate(x: np.ndarray, weights: np.ndarray, step: int) -> np.ndarray:
    """
    Correlate x (L,) with weights (K,), keeping every step-th output of the valid part.

    Returns y (n,), y[i] = sum_k weights[k] x[i step + k], n = (L - K) // step + 1.
    Polyphase: ceil(K / step) matrix-vector products on views of x.
    """
    size = len(weights)
    count = (len(x) - size) // step + 1
    if count <= 0:
        return np.zeros(0)
    taps = -(-size // step)
    padded = np.zeros(taps * step)
    padded[:size] = weights
    blocks = count + taps - 1
    if len(x) < blocks * step:
        x = np.concatenate((x, np.zeros(blocks * step - len(x))))
    data = x[:blocks * step].reshape(blocks, step)
    out = data[:count] @ padded[:step]
    for tap in range(1, taps):
        out += data[tap:tap + count] @ padded[tap * step:(tap + 1) * step]
    return out


def filter_full(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Correlate x (L,) with weights (K,) at every sample of the valid part (L-K+1,), by FFT."""
    size, length = len(weights), len(x)
    if length < size:
        return np.zeros(0)
    fft_size = 1 << (length + size - 2).bit_length()
    offset = float(np.mean(x))
    spectrum = np.fft.rfft(x - offset, fft_size) * np.fft.rfft(weights[::-1], fft_size)
    return np.fft.irfft(spectrum, fft_size)[size - 1:length] + offset * weights.sum()


def split_segments(times: np.ndarray, gap_factor: float = GAP_FACTOR) -> list[slice]:
    """Cut (N,) increasing times [s] where a step exceeds gap_factor x the median step."""
    steps = np.diff(times)
    if len(steps) == 0:
        return [slice(0, len(times))]
    cuts = np.flatnonzero(steps > gap_factor * np.median(steps)) + 1
    bounds = np.concatenate(([0], cuts, [len(times)]))
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


@dataclasses.dataclass
class Segment:
    """One stretch between gaps: log rows, step dt [s], the differentiator's kernels."""

    rows: slice
    dt: float
    half: int                 # the window is 2 half + 1 samples
    step: int                 # the filtered equation is kept every step samples
    first: np.ndarray         # SG first-derivative weights (2 half + 1,)
    second: np.ndarray        # SG second-derivative weights (2 half + 1,)
    smoother: np.ndarray      # g, implied by `second` (2 half - 1,)

    @property
    def interior(self) -> slice:
        """Log rows with a central difference: all but the first and the last."""
        return slice(self.rows.start + 1, self.rows.stop - 1)

    @property
    def centres(self) -> np.ndarray:
        """Log rows of the window centres at which the filtered equation is kept."""
        count = (self.rows.stop - self.rows.start - 2 * self.half - 1) // self.step + 1
        return self.rows.start + self.half + self.step * np.arange(count)

    def filtered(self, interior_values: np.ndarray) -> np.ndarray:
        """Apply g to values on the interior rows, at the centres."""
        return filter_decimate(interior_values, self.smoother, self.step)


def make_segment(times: np.ndarray, rows: slice, window: float, order: int) -> Optional[Segment]:
    """
    Return the Segment of one stretch between gaps, or None when it is too short to fit.

    times [s] (n,) of the log rows ``rows``; the step dt is their median step; the window is
    ``window`` [s] (at least SG_MIN_SAMPLES samples and order // 2 + 1 each side); the stretch
    needs MIN_DEGREES_OF_FREEDOM samples beyond one window.
    """
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    half = max(int(round(window / dt / 2)) if dt else 0, (SG_MIN_SAMPLES - 1) // 2,
               order // 2 + 1)
    if len(times) < 2 * half + 1 + MIN_DEGREES_OF_FREEDOM:
        return None
    second = savgol_kernel(half, order, 2, dt)
    return Segment(rows, dt, half, max(1, (2 * half + 1) // SG_OUTPUTS_PER_WINDOW),
                   savgol_kernel(half, order, 1, dt), second, implied_smoother(second, dt))


def sample_states(log: JointLog, window: float = SG_WINDOW, order: int = SG_ORDER,
                  gap_factor: float = GAP_FACTOR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return q [rad], qd [rad/s], qdd [rad/s^2] (N, J) at every sample, Savitzky-Golay estimates.

    The fits' differentiator, centred on each sample of each stretch between gaps, on the
    samples' true times where a stretch is uneven (jitter, a dropped sample); qd is the log's
    velocity when it has one. NaN where no window fits: half a window at each end of a
    stretch, and stretches shorter than a window.
    """
    from arm_kinematics.identification.timing import is_uniform, states_on_samples

    out = [np.full(log.position.shape, np.nan) for _ in range(3)]
    for rows in split_segments(log.times, gap_factor):
        seg = make_segment(log.times[rows], rows, window, order)
        if seg is None:
            continue
        inner = slice(rows.start + seg.half, rows.stop - seg.half)
        position = log.position[rows]
        times = log.times[rows]
        if not is_uniform(times):
            centred = np.arange(seg.half, len(times) - seg.half)
            for values, part in zip(out, states_on_samples(times, position, seg.half, order,
                                                           which=centred)):
                values[inner] = part[centred]
        else:
            for values, weights in zip(out, (savgol_kernel(seg.half, order, 0, seg.dt),
                                             seg.first, seg.second)):
                values[inner] = np.column_stack(
                    [filter_full(np.ascontiguousarray(c), weights) for c in position.T])
        if log.velocity is not None:
            out[1][inner] = log.velocity[inner]
    return out[0], out[1], out[2]


# numpy, not scipy.stats.median_abs_deviation: it agrees (2e-16, with center 0: the MAD of
# differences about zero, not about their median) but takes 1.1x (1e6 samples) to 3x (5e3)
# longer, and scipy is no runtime dependency of the package.
def noise_level(x: np.ndarray) -> float:
    """White-noise level of a smooth signal (L,), from third differences (MAD) of a subset."""
    stride = max(1, len(x) // NOISE_SAMPLES)
    start = np.arange(0, len(x) - NOISE_DIFFERENCE_ORDER, stride)
    weights = [(-1) ** (NOISE_DIFFERENCE_ORDER - k) * math.comb(NOISE_DIFFERENCE_ORDER, k)
               for k in range(NOISE_DIFFERENCE_ORDER + 1)]
    differences = sum(w * x[start + k] for k, w in enumerate(weights))
    gain = math.sqrt(math.comb(2 * NOISE_DIFFERENCE_ORDER, NOISE_DIFFERENCE_ORDER))
    return float(MAD_SCALE * np.median(np.abs(differences)) / gain) if len(start) else 0.0


def fill_dropped_samples(log: JointLog, max_missing: int = MAX_FILLED_SAMPLES) -> JointLog:
    """
    Fill short runs of dropped samples so the differentiator sees an even grid.

    Where consecutive stamps are a whole number k (2 <= k <= max_missing + 1) of median steps
    apart, the k - 1 missing samples are put back: position, velocity and effort by cubic
    Lagrange interpolation through the two samples on each side (O(h^4) error for smooth
    motion; linear at the log's ends), the phase label of the sample before. The log's
    notes say how many were filled. A log without such runs comes back unchanged.
    """
    if len(log) < 4:
        return log
    dt = float(np.median(np.diff(log.times)))
    ratio = np.diff(log.times) / dt
    whole = np.round(ratio)
    runs = np.flatnonzero((whole >= 2) & (whole <= max_missing + 1)
                          & (np.abs(ratio - whole) < 0.25))
    if len(runs) == 0:
        return log
    counts = (whole[runs] - 1).astype(int)
    before = np.repeat(runs, counts)                      # sample i: the gap is (i, i + 1)
    offset = np.concatenate([np.arange(1, c + 1) for c in counts])
    times = log.times[before] + offset * (log.times[before + 1] - log.times[before]) / (
        counts.repeat(counts) + 1)
    nodes = np.clip(before[:, None] + np.arange(-1, 3), 0, len(log) - 1)   # i-1, i, i+1, i+2
    x = log.times[nodes]
    weights = np.ones((len(times), 4))
    for a in range(4):
        for b in range(4):
            if a != b:
                with np.errstate(divide='ignore', invalid='ignore'):
                    factor = (times - x[:, b]) / (x[:, a] - x[:, b])
                # Repeated nodes (clipped at the ends) drop out: linear there.
                weights[:, a] *= np.where(x[:, a] == x[:, b], 1.0, factor)
    weights[np.isnan(weights)] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)

    def filled(values: Optional[np.ndarray]) -> Optional[np.ndarray]:
        if values is None:
            return None
        new = np.einsum('nk,nkj->nj', weights, values[nodes])
        return np.insert(values, before + 1, new, axis=0)

    phase = None if log.phase is None else np.insert(log.phase, before + 1, log.phase[before])
    return dataclasses.replace(
        log, times=np.insert(log.times, before + 1, times), position=filled(log.position),
        velocity=filled(log.velocity), effort=filled(log.effort), phase=phase,
        notes=tuple(log.notes) + (f'{len(times)} dropped samples filled by interpolation',))
