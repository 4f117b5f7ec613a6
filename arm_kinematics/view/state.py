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
* :class:`MoveRequest`, :class:`MoveGate`, :class:`MoveReport`: a ``move_to`` goal, the
  client's one-goal-at-a-time rule (motion_node rejects a second goal while one is active, so
  a new target cancels the running goal and is sent once that one has ended; only the newest
  waits), and what the page says of the goal.

Times are seconds on a monotonic clock.
"""

from __future__ import annotations

import dataclasses
import math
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


# IKAnswer's code while solve_ik is not there: the request waits and is sent when it appears.
WAITING = 'WAITING'


@dataclasses.dataclass(frozen=True)
class IKAnswer:
    """
    What ``solve_ik`` answered for ``request``.

    ``positions`` in the arm's joint order [rad] when ``ok``; else ``code`` (the error code's
    name, TIMEOUT or CALL_FAILED when no answer came, WAITING while the service is not there)
    and ``message`` say why. ``seconds`` is the call's round trip [s].
    """

    request: IKRequest
    ok: bool
    code: str
    message: str
    positions: Optional[tuple[float, ...]]
    seconds: float

    @property
    def waiting(self) -> bool:
        """Return True for no answer yet: the service is not there, the request waits."""
        return self.code == WAITING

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


# The move_to goal's motion constants, by their names in MoveTo.action.
MOTIONS = ('PTP', 'LIN')


@dataclasses.dataclass(frozen=True)
class MoveRequest:
    """
    A ``move_to`` goal: tool position [m] in the base frame, pitch and roll [rad].

    ``motion`` is one of :data:`MOTIONS`; ``velocity_scaling`` in (0, 1].
    """

    target: tuple[float, float, float]
    pitch: float
    roll: float
    motion: str = MOTIONS[0]
    velocity_scaling: float = 1.0
    serial: int = 0


class MoveGate:
    """
    One ``move_to`` goal at a time, the newest target replacing the running one; thread-safe.

    The server rejects a goal while another is active, so a new request cancels the active
    goal (the arm stops along its path) and waits until that goal has ended; requests that
    come meanwhile replace the waiting one. Each method returns what to do now: ``('send',
    request)``, ``('cancel', None)`` or None (nothing).

    * :meth:`offer`: a new request.
    * :meth:`stop`: cancel the active goal and drop the waiting request.
    * :meth:`accepted`, :meth:`rejected`: the server's answer to the goal sent.
    * :meth:`ended`: the goal's result came (or the goal was given up).
    """

    IDLE, SENDING, ACTIVE, CANCELLING = 'idle', 'sending', 'active', 'cancelling'

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.state = self.IDLE
        self.waiting: Optional[MoveRequest] = None
        self._cancel_wanted = False          # asked while the goal's answer was pending

    def offer(self, request: MoveRequest) -> Optional[tuple[str, Optional[MoveRequest]]]:
        """Send ``request`` now if no goal is out, else cancel that goal and let it wait."""
        with self._lock:
            if self.state == self.IDLE:
                self.state = self.SENDING
                return ('send', request)
            self.waiting = request
            return self._cancel()

    def stop(self) -> Optional[tuple[str, Optional[MoveRequest]]]:
        """Cancel the goal out (if any); nothing waits any more."""
        with self._lock:
            self.waiting = None
            return None if self.state == self.IDLE else self._cancel()

    def accepted(self) -> Optional[tuple[str, Optional[MoveRequest]]]:
        """Note the goal accepted: cancel it at once if it was replaced or stopped meanwhile."""
        with self._lock:
            self.state = self.ACTIVE
            if self._cancel_wanted:
                self._cancel_wanted = False
                return self._cancel()
            return None

    def rejected(self) -> Optional[tuple[str, Optional[MoveRequest]]]:
        """Note the goal refused, another client's being active: send the waiting request."""
        return self.ended()

    def ended(self) -> Optional[tuple[str, Optional[MoveRequest]]]:
        """Note the goal ended: return the waiting request to send (now out), or None."""
        with self._lock:
            self._cancel_wanted = False
            request, self.waiting = self.waiting, None
            self.state = self.IDLE if request is None else self.SENDING
            return None if request is None else ('send', request)

    def _cancel(self) -> Optional[tuple[str, Optional[MoveRequest]]]:
        if self.state == self.SENDING:           # no handle yet: cancel once accepted
            self._cancel_wanted = True
            return None
        if self.state == self.ACTIVE:
            self.state = self.CANCELLING
            return ('cancel', None)
        return None                              # cancelling already


@dataclasses.dataclass(frozen=True)
class MoveReport:
    """
    What the page says of a ``move_to`` goal: ``phase`` and, when it has ended, its outcome.

    ``phase``: 'unavailable' (no server: nothing sent), 'sent', 'moving', 'cancelling',
    'replaced' (cancelled for a newer target, which is sent next), 'ended' or 'rejected'.
    ``code`` is the result's error-code name, ``message`` its reason; ``progress`` (0..1) and
    ``tracking_error`` [m] come from the feedback, ``position_error`` [m] and ``duration`` [s]
    from the result.
    """

    request: Optional[MoveRequest]
    phase: str
    success: bool = False
    code: str = ''
    message: str = ''
    progress: float = 0.0
    tracking_error: float = 0.0
    position_error: float = math.nan
    duration: float = math.nan

    def describe(self) -> str:
        """Return the sentence the page shows (markdown)."""
        where = '' if self.request is None else (
            f' {self.request.motion} to ' + ', '.join(
                f'{v:.3f}' for v in self.request.target).join('()') + ' m')
        if self.phase == 'unavailable':
            return (f'move_to:{where}: **nothing moved**: the action server is not there: is '
                    'motion_node running?')
        if self.phase == 'sent':
            return f'move_to:{where}: sent'
        if self.phase == 'moving':
            return (f'move_to:{where}: **moving**, {self.progress:.0%}, tracking error '
                    f'{self.tracking_error * 1e3:.2f} mm')
        if self.phase == 'cancelling':
            return f'move_to:{where}: **stopping** along the path'
        if self.phase == 'replaced':
            return f'move_to:{where}: stopping along the path for the newer target'
        if self.phase == 'rejected':
            return (f'move_to:{where}: **rejected**: motion_node runs one goal at a time and '
                    'another one is active')
        if self.success:
            return (f'move_to:{where}: **reached**, position error '
                    f'{self.position_error * 1e3:.2f} mm after {self.duration:.2f} s')
        return f'move_to:{where}: **not reached**: {self.code}: {self.message}'
