"""
What the browser view keeps between its ROS thread and its drawing (plain Python, no ROS).

* :class:`Latest`: the newest value of a stream and how many came; older ones are dropped,
  never queued.
* :class:`Freshness`: when a stream last delivered, at what rate, and the sentence the page
  shows (live, stale for how long, or never received).
* :class:`Ticker`: decimation to the display rate, and a frames-per-second count.
* :class:`OneInFlight`: at most one request outstanding; while it is, only the newest request
  waits (dragging a target asks for many solutions, the last one matters).
* :class:`IKRequest`, :class:`IKAnswer`: a target asked for and what ``solve_ik`` said.

Times are seconds on a monotonic clock.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any, Generic, Optional, TypeVar

from arm_kinematics.core.monitor import StreamMonitor

import numpy as np

T = TypeVar('T')


class Latest(Generic[T]):
    """The newest value put, with a count; thread-safe (one writer and any readers)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value: Optional[T] = None
        self._count = 0

    def put(self, value: T) -> None:
        """Replace the value (the previous one is dropped)."""
        with self._lock:
            self._value = value
            self._count += 1

    @property
    def count(self) -> int:
        """Return how many values were put so far."""
        return self._count

    def get(self) -> tuple[int, Optional[T]]:
        """Return (count, value): the value is None until one was put."""
        with self._lock:
            return self._count, self._value

    def newer(self, seen: int) -> tuple[int, Optional[T]]:
        """Return (count, value) if a value came after count ``seen``, else (seen, None)."""
        with self._lock:
            if self._count == seen:
                return seen, None
            return self._count, self._value

    def take(self) -> Optional[T]:
        """Return the value and clear it (None if there is none)."""
        with self._lock:
            value, self._value = self._value, None
            return value


class Freshness(StreamMonitor):
    """
    Arrival of one stream: :meth:`seen` per message, :meth:`describe` for the page.

    A :class:`~arm_kinematics.core.monitor.StreamMonitor` (stale after ``stale_after_s`` [s]
    without a message, as fk_node's diagnostics say), with the page's rate, counted over
    windows of at least ``rate_window_s`` [s], and its sentence.
    """

    def __init__(self, topic: str, stale_after_s: float, rate_window_s: float = 1.0) -> None:
        super().__init__(topic, stale_after_s)
        self.rate_window_s = rate_window_s
        self._window_start: Optional[float] = None
        self._window_count = 0
        self.rate_hz = 0.0

    # One message received at ``now`` [s] (cheap: called for every message).
    seen = StreamMonitor.good

    @property
    def count(self) -> int:
        """Return how many messages came."""
        return self.good_count

    @property
    def last(self) -> Optional[float]:
        """Return when the latest message came [s], or None."""
        return self.last_good

    def update_rate(self, now: float) -> float:
        """Return the arrival rate [Hz], recounted once a window has passed."""
        if self._window_start is None:
            self._window_start, self._window_count = now, self.count
        elif now - self._window_start >= self.rate_window_s:
            self.rate_hz = (self.count - self._window_count) / (now - self._window_start)
            self._window_start, self._window_count = now, self.count
        if self.is_stale(now):
            self.rate_hz = 0.0
        return self.rate_hz

    def describe(self, now: float) -> str:
        """One line for the page: live at a rate, stale for how long, or never received."""
        rate = self.update_rate(now)
        if self.last is None:
            return f'{self.topic}: none received yet'
        age = now - self.last
        if age > self.stale_after_s:
            return f'{self.topic}: STALE, none for {age:.1f} s (the last one is shown)'
        return f'{self.topic}: live, {rate:.0f} Hz'


class Ticker:
    """Decimation to ``rate_hz``, and a count of the ticks that did work (frames per second)."""

    def __init__(self, rate_hz: float, fps_window_s: float = 1.0) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f'rate_hz must be > 0, got {rate_hz}')
        self.period = 1.0 / rate_hz
        self.fps_window_s = fps_window_s
        self.next_at: Optional[float] = None
        self.fps = 0.0
        self._frames = 0
        self._window_start: Optional[float] = None

    def due(self, now: float) -> bool:
        """Return True once per period (a late tick does not make the next ones come faster)."""
        if self.next_at is None or now >= self.next_at:
            if self.next_at is None or now - self.next_at > self.period:
                self.next_at = now + self.period
            else:
                self.next_at += self.period
            return True
        return False

    def wait_s(self, now: float) -> float:
        """Return the time [s] until the next tick is due (0 if it is)."""
        return 0.0 if self.next_at is None else max(0.0, self.next_at - now)

    def frame(self, now: float) -> None:
        """Count one frame drawn at ``now`` [s]; ``fps`` is recounted once a window passed."""
        self._frames += 1
        if self._window_start is None:
            self._window_start, self._frames = now, 0
        elif now - self._window_start >= self.fps_window_s:
            self.fps = self._frames / (now - self._window_start)
            self._window_start, self._frames = now, 0

    def idle(self, now: float) -> None:
        """Note a tick with nothing new to draw (fps falls to 0 when nothing comes)."""
        if self._window_start is not None and now - self._window_start >= self.fps_window_s:
            self.fps = self._frames / (now - self._window_start)
            self._window_start, self._frames = now, 0


class OneInFlight(Generic[T]):
    """
    At most one request outstanding; thread-safe.

    :meth:`offer` returns the request to send now, or None when one is already out (the offered
    one then waits, replacing any older waiting one). :meth:`done` ends the outstanding one and
    returns the waiting one to send next (it is then outstanding), or None.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._busy = False
        self._waiting: Optional[T] = None

    @property
    def busy(self) -> bool:
        """Return True while a request is outstanding."""
        return self._busy

    def offer(self, request: T) -> Optional[T]:
        """Return ``request`` if it may go now, else keep it as the one waiting."""
        with self._lock:
            if self._busy:
                self._waiting = request
                return None
            self._busy = True
            return request

    def done(self) -> Optional[T]:
        """End the outstanding request; return the waiting one (now outstanding) or None."""
        with self._lock:
            request, self._waiting = self._waiting, None
            self._busy = request is not None
            return request


@dataclasses.dataclass(frozen=True)
class IKRequest:
    """A target asked for: tool position [m] in the base frame, approach pitch and roll [rad]."""

    target: tuple[float, float, float]
    pitch: float
    roll: float
    seed: Optional[tuple[float, ...]] = None
    serial: int = 0


@dataclasses.dataclass(frozen=True)
class IKAnswer:
    """
    What ``solve_ik`` answered for ``request``.

    ``positions`` in the arm's joint order [rad] when ``ok``; else ``code`` (the error code's
    name, or NO_SERVICE / TIMEOUT when no answer came) and ``message`` say why. ``seconds`` is
    the call's round trip [s].
    """

    request: IKRequest
    ok: bool
    code: str
    message: str
    positions: Optional[tuple[float, ...]]
    seconds: float

    def reason(self) -> str:
        """Return the sentence the page shows for a failure ('' on success)."""
        return '' if self.ok else f'{self.code}: {self.message}'


def estimates_table(method: str, rows: list[dict[str, Any]]) -> str:
    """
    Markdown table of identified joint dynamics (the fields of JointEstimate, one dict each).

    NaN (not identified) is written as "n/a".
    """
    def number(value: float, digits: int = 4) -> str:
        return 'n/a' if value != value else f'{value:.{digits}g}'

    lines = [f'method: {method or "?"}', '',
             '| joint | I [kg m²] | B [N m s/rad] | gc [N m] | gs [N m] | R² | samples |',
             '|---|---|---|---|---|---|---|']
    for row in rows:
        lines.append(
            f'| {row["joint_name"]} | {number(row["inertia"])} | {number(row["damping"])} | '
            f'{number(row["gravity_cos"])} | {number(row["gravity_sin"])} | '
            f'{number(row["r2"], 3)} | {row["samples"]} |')
    return '\n'.join(lines)


def torque_series(message: Any) -> Optional[tuple[np.ndarray, dict]]:
    """
    Return (times [s] (N,), {joint: (measured, predicted) [N m] (N,)}) of a TorqueComparison.

    None when the arrays do not fit together (N x J each), so a bad message draws nothing.
    """
    times = np.asarray(message.times, dtype=float)
    joints = list(message.joint_names)
    size = len(times) * len(joints)
    if not joints or not len(times) or len(message.measured) != size or len(
            message.predicted) != size:
        return None
    measured = np.asarray(message.measured, dtype=float).reshape(len(times), len(joints))
    predicted = np.asarray(message.predicted, dtype=float).reshape(len(times), len(joints))
    return times, {joint: (measured[:, j], predicted[:, j]) for j, joint in enumerate(joints)}
