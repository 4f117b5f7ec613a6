"""
Derivatives on a real log's own timestamps: jitter, holes and the ends of the data (numpy only).

A real log is not an even grid: its steps jitter (a 1 kHz driver stamps 0.7-2 ms apart) and it
has holes (messages lost). Here the Savitzky-Golay differentiator is the least-squares
polynomial of order ``order`` through a window of K consecutive samples at their true times
t_i: at a point t_c, with x_i = (t_i - t_m) / h (t_m, h the window's midpoint and half span)
and V_ip = x_i^p,

    q^(d)(t_c) = sum_i w_i q_i,   w = d/dx^d [1, x_c, ..., x_c^order] (V^T V)^-1 V^T / h^d,

which is exact for every polynomial of degree <= order, whatever the spacing (tested); on an
even grid it is the classic kernel (:func:`~arm_kinematics.identification.filters.savgol_kernel`).

What cuts a log: a step longer than HOLE_GAP_FACTOR median steps, i.e. more than
HOLE_SAMPLES missing samples (with room for jitter). Jitter and shorter holes are
differentiated across on the true times. Near a segment's ends the window is the segment's
first or last K samples, evaluated off centre (one-sided); a segment shorter than a window is
one window of all its samples, if it has at least :func:`min_samples`. Units: s, rad.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

HOLE_SAMPLES = 10             # holes of up to this many missing samples do not cut a log
HOLE_GAP_FACTOR = 12.0        # a step over this many median steps is a gap (11 + jitter)
UNIFORM_TOLERANCE = 1e-6      # steps within this share of the median step count as even
CHUNK_POINTS = 2048           # estimates computed together (memory: CHUNK_POINTS x K x order)


def min_samples(order: int) -> int:
    """Fewest samples of a segment that is differentiated at all (2 order + 1)."""
    return 2 * order + 1


def is_uniform(times: np.ndarray) -> bool:
    """Whether the steps of (n,) increasing times [s] are equal within UNIFORM_TOLERANCE."""
    steps = np.diff(times)
    if len(steps) == 0:
        return True
    dt = float(np.median(steps))
    return bool(np.max(np.abs(steps - dt)) <= UNIFORM_TOLERANCE * dt)


def polynomial_weights(window_times: np.ndarray, at: np.ndarray, order: int,
                       derivatives=(0, 1, 2)) -> np.ndarray:
    """
    Least-squares polynomial weights on true times (module docstring).

    window_times (n, K) [s]: each window's sample times, increasing; at (n,) [s]: where each
    estimate is taken (inside its window). Returns W (len(derivatives), n, K): the d-th
    derivative at ``at`` is ``sum_k W[d, :, k] x[:, k]`` [unit / s^d].
    """
    window_times = np.atleast_2d(np.asarray(window_times, float))
    mid = 0.5 * (window_times[:, :1] + window_times[:, -1:])
    half = 0.5 * (window_times[:, -1:] - window_times[:, :1])
    x = (window_times - mid) / half                                     # (n, K) in [-1, 1]
    powers = np.arange(order + 1)
    vander = np.empty(x.shape + (order + 1,))                           # (n, K, p)
    vander[..., 0] = 1.0
    for p in powers[1:]:
        vander[..., p] = vander[..., p - 1] * x
    gram = np.matmul(np.transpose(vander, (0, 2, 1)), vander)          # (n, p, p)
    xc = ((np.asarray(at, float)[:, None] - mid) / half)[:, 0]          # (n,)
    out = []
    for d in derivatives:
        # d/dx^d x^p at xc: p! / (p - d)! xc^(p - d); then w = V (V^T V)^-1 e (gram symmetric)
        falling = np.array([math.perm(int(p), d) for p in powers], float)
        evaluate = falling * np.where(powers >= d, xc[:, None] ** np.maximum(powers - d, 0), 0)
        solved = np.linalg.solve(gram, evaluate[:, :, None])            # (n, p, 1)
        out.append(np.matmul(vander, solved)[:, :, 0] / half ** d)
    return np.stack(out)


def window_starts(count: int, size: int) -> np.ndarray:
    """First row (count,) of each sample's window of ``size`` rows: centred, one-sided at ends."""
    half = size // 2
    return np.clip(np.arange(count) - half, 0, max(count - size, 0))


def states_on_samples(times: np.ndarray, position: np.ndarray, half: int, order: int,
                      velocity: Optional[np.ndarray] = None,
                      which: Optional[np.ndarray] = None,
                      derivatives: tuple[int, ...] = (0, 1, 2)) -> tuple[np.ndarray, ...]:
    """
    Return q, qd, qdd (n, J) at every sample of one segment, on its true times.

    The window is 2 half + 1 samples (all of them if the segment is shorter), centred where it
    fits and one-sided at the ends. qd is ``velocity`` when given. NaN throughout when the
    segment has fewer than :func:`min_samples` samples; ``which`` (rows): only those are
    estimated, the others stay NaN. ``derivatives``: the ones to return, in that order.
    """
    count = len(times)
    position = np.asarray(position, float).reshape(count, -1)
    out = [np.full(position.shape, np.nan) for _ in derivatives]
    if count < min_samples(order):
        return tuple(out)
    size = min(2 * half + 1, count)
    starts = window_starts(count, size)
    offsets = np.arange(size)
    wanted = np.arange(count) if which is None else np.asarray(which, int)
    for begin in range(0, len(wanted), CHUNK_POINTS):
        rows = wanted[begin:begin + CHUNK_POINTS]
        index = starts[rows, None] + offsets                           # (n, K)
        weights = polynomial_weights(times[index], times[rows], order, derivatives)
        windows = position[index]                                      # (n, K, J)
        for values, w in zip(out, weights):
            values[rows] = np.einsum('nk,nkj->nj', w, windows)
    if velocity is not None and 1 in derivatives:
        out[derivatives.index(1)] = np.array(velocity, float).reshape(position.shape)
    return tuple(out)


def centre_states(times: np.ndarray, position: np.ndarray, extra: list, half: int, step: int,
                  order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """
    Return the fit's filtered values at its window centres, on true times.

    Centres every ``step`` rows from row ``half`` while a whole window of 2 half + 1 rows fits
    (the even grid's centres). Returns q, qd, qdd (m, J) of ``position`` (n, J) and, for each
    (n, J) array of ``extra``, its order-0 smoothing (the same window, weights w0).
    """
    size = 2 * half + 1
    count = (len(times) - size) // step + 1
    if count <= 0:
        joints = np.asarray(position).shape[1]
        empty = np.zeros((0, joints))
        return empty, empty, empty, [empty for _ in extra]
    centres = half + step * np.arange(count)
    q, qd, qdd = (np.zeros((count, position.shape[1])) for _ in range(3))
    smoothed = [np.zeros((count, x.shape[1])) for x in extra]
    offsets = np.arange(-half, half + 1)
    for begin in range(0, count, CHUNK_POINTS):
        at = slice(begin, min(count, begin + CHUNK_POINTS))
        index = centres[at, None] + offsets
        weights = polynomial_weights(times[index], times[centres[at]], order)
        for values, w in zip((q, qd, qdd), weights):
            values[at] = np.einsum('nk,nkj->nj', w, position[index])
        for values, x in zip(smoothed, extra):
            values[at] = np.einsum('nk,nkj->nj', weights[0], x[index])
    return q, qd, qdd, smoothed


def segment_states(times: np.ndarray, position: np.ndarray, half: int, order: int,
                   derivatives: tuple[int, ...] = (0, 1, 2),
                   which: Optional[np.ndarray] = None) -> tuple[np.ndarray, ...]:
    """
    Return q, qd, qdd (n, J) at every sample of one segment (no gap), window 2 half + 1.

    On an even segment the interior is the classic kernel by FFT and the ends are one-sided;
    otherwise every estimate is on the true times (:func:`states_on_samples`). NaN when the
    segment has fewer than :func:`min_samples` samples. ``derivatives``: the ones to return,
    in that order (the velocity alone: (1,)). ``which`` (rows): on uneven times only those are
    estimated, the others NaN (an even segment is estimated throughout: it costs little).
    """
    from arm_kinematics.identification.filters import filter_full, savgol_kernel

    position = np.asarray(position, float).reshape(len(times), -1)
    size = 2 * half + 1
    if not (is_uniform(times) and len(times) > 2 * size):
        return states_on_samples(times, position, half, order, which=which,
                                 derivatives=derivatives)
    dt = float(np.median(np.diff(times)))
    ends = np.r_[0:half, len(times) - half:len(times)]
    inner = slice(half, len(times) - half)
    out = []
    for part, d in zip(states_on_samples(times, position, half, order, which=ends,
                                         derivatives=derivatives), derivatives):
        block = np.empty(part.shape)
        block[ends] = part[ends]
        weights = savgol_kernel(half, order, d, dt)
        block[inner] = np.column_stack(
            [filter_full(np.ascontiguousarray(c), weights) for c in position.T])
        out.append(block)
    return tuple(out)


def log_states(times: np.ndarray, position: np.ndarray, velocity: Optional[np.ndarray],
               window: float, order: int, gap_factor: float = HOLE_GAP_FACTOR,
               min_half: int = 3,
               which: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return q [rad], qd [rad/s], qdd [rad/s^2] (N, J) at every sample of a log.

    The log is cut where a step exceeds gap_factor median steps; each segment's window is
    ``window`` [s] at its median step (at least 2 max(min_half, order // 2 + 1) + 1 samples),
    estimated by :func:`segment_states`. qd is ``velocity`` when given. NaN only in segments
    shorter than :func:`min_samples`. ``which`` (increasing rows): the samples wanted; the
    others may be left NaN (see :func:`segment_states`).
    """
    from arm_kinematics.identification.filters import split_segments

    position = np.asarray(position, float)
    out = [np.full(position.shape, np.nan) for _ in range(3)]
    for rows in split_segments(times, gap_factor):
        t = times[rows]
        if len(t) < min_samples(order):
            continue
        dt = float(np.median(np.diff(t)))
        half = max(int(round(window / dt / 2)), min_half, order // 2 + 1)
        wanted = None
        if which is not None:
            inside = which[(which >= rows.start) & (which < rows.stop)]
            if len(inside) == 0:
                continue
            wanted = inside - rows.start
        for values, part in zip(out, segment_states(t, position[rows], half, order,
                                                    which=wanted)):
            values[rows] = part
        if velocity is not None:
            out[1][rows] = velocity[rows]
    return out[0], out[1], out[2]
