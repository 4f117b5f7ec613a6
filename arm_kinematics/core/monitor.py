"""
Health of an input stream: is it arriving, how fast, how much of it is refused; its pace (no ROS).

Times are seconds on a monotonic clock, so sim-time resets and bag replays (time jumping
backwards) cannot make a stream look fresh or stuck.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Optional

OK = 'OK'
WARN = 'WARN'
# Wall time a command stamped in stream time is given to reach its controller, this process'
# backlog of samples included [s] (StreamPace.lead turns it into stream time).
COMMAND_TRANSIT_S = 0.5


@dataclasses.dataclass(frozen=True)
class StreamReport:
    """One look at a stream: level OK or WARN, a sentence, and figures for diagnostics."""

    level: str
    message: str
    values: dict


class StreamMonitor:
    """Counts good and refused messages of one stream and says when it went stale."""

    def __init__(self, topic: str, stale_after_s: float) -> None:
        if not stale_after_s > 0.0:
            raise ValueError(f'stale_after_s must be > 0 s, got {stale_after_s}')
        self.topic = topic
        self.stale_after_s = stale_after_s
        self.good_count = 0
        self.refused_count = 0
        self.last_problem = ''
        self._last_good: Optional[float] = None
        self._reported_at: Optional[float] = None
        self._good_at_report = 0

    @property
    def last_good(self) -> Optional[float]:
        """Return when the latest good message came [s], or None."""
        return self._last_good

    def good(self, now: float) -> None:
        """Note a message that was used, received at ``now`` [s]."""
        self.good_count += 1
        self._last_good = now

    def refused(self, problem: str) -> None:
        """Note a message that was refused, and why."""
        self.refused_count += 1
        self.last_problem = problem

    def is_stale(self, now: float) -> bool:
        """Return True when no good message came for longer than ``stale_after_s``."""
        return self._last_good is None or now - self._last_good > self.stale_after_s

    def report(self, now: float) -> StreamReport:
        """Summarise the stream since the previous report."""
        span = None if self._reported_at is None else now - self._reported_at
        rate = (self.good_count - self._good_at_report) / span if span else 0.0
        self._reported_at, self._good_at_report = now, self.good_count
        values = {'rate_hz': f'{rate:.1f}', 'received': str(self.good_count),
                  'refused': str(self.refused_count), 'last_problem': self.last_problem}
        if self._last_good is None:
            return StreamReport(WARN, f'no {self.topic} received yet', values)
        age = now - self._last_good
        values['age_s'] = f'{age:.3f}'
        if age > self.stale_after_s:
            return StreamReport(
                WARN, f'{self.topic} stale: none for {age:.2f} s (limit {self.stale_after_s:g} s)',
                values)
        return StreamReport(OK, f'receiving {self.topic} at {rate:.1f} Hz', values)


class StreamPace:
    """
    How fast a stream's stamps advance against a monotonic clock, and the lead a command needs.

    A command stamped in stream time (a trajectory's ``header.stamp``) must reach its
    controller before its first point is due. The trip (and this process' backlog) takes wall
    time, and in simulated time at x10 one wall second is ten stream seconds: ``lead(wall_s)``
    is the stream time that ``wall_s`` [s] of wall time takes at the pace measured over the
    latest ``span_s`` [s] of arrivals; pace 1 (real time) until they span half of it (samples
    that queued up and came in a burst are no pace). Stamps going back (a sim-time reset) start
    the measurement again.
    """

    def __init__(self, span_s: float = 2.0) -> None:
        if not span_s > 0.0:
            raise ValueError(f'span_s must be > 0 s, got {span_s}')
        self.span_s = span_s
        self._marks: collections.deque[tuple[float, float]] = collections.deque()

    def arrived(self, stamp: float, now: float) -> None:
        """Note a message stamped ``stamp`` [s, stream time] that arrived at ``now`` [s]."""
        marks = self._marks
        if marks and stamp < marks[-1][0]:     # time went back (sim time reset, bag replay)
            marks.clear()
        marks.append((stamp, now))
        while len(marks) > 2 and now - marks[1][1] >= self.span_s:
            marks.popleft()

    @property
    def measured(self) -> bool:
        """Return whether the arrivals span half of ``span_s`` (a burst alone is no pace)."""
        return len(self._marks) >= 2 and self._marks[-1][1] - self._marks[0][1] >= self.span_s / 2

    def pace(self) -> float:
        """Return stream seconds per wall second (1.0 before it is measured; never below 0)."""
        if not self.measured:
            return 1.0
        (first_stamp, first_wall), (last_stamp, last_wall) = self._marks[0], self._marks[-1]
        return max(0.0, (last_stamp - first_stamp) / (last_wall - first_wall))

    def lead(self, wall_s: float) -> float:
        """Return the stream time [s] that ``wall_s`` [s] of wall time takes at this pace."""
        return self.pace() * wall_s
