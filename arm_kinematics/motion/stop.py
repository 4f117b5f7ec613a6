"""
Stopping a planned motion along its path: what a cancelled goal does.

Both kinds of motion move on a path q(s), s in [0, 1]: a PTP on the straight joint-space line
(:class:`~arm_kinematics.motion.ptp.JointLine`, Ruckig phase-synchronised), a LIN on its IK
path (:class:`~arm_kinematics.motion.lin.LinePath`). From the state at the cancel instant, s0
and ds/dt = sd0, the path parameter decelerates at a constant rate u to rest::

    s(t) = s0 + sd0 t - u t^2 / 2,   stopping after sd0 / u at s0 + sd0^2 / (2 u)

so the joints (and a LIN's tool point) stay on the path. Joint j's acceleration is
``q'_j(s) (-u) + q''_j(s) sd^2`` with sd <= sd0, so u is the largest rate that keeps
``|q'_j| u + |q''_j| sd0^2 <= a_j`` on the whole stretch it takes (found by growing the
stretch until it holds, ``STOP_ITERATIONS`` at most). A motion that would reach its own end
first simply runs on to it. The path acceleration steps at the cancel instant (jerk limits
are not kept by a stop).
"""

from __future__ import annotations

from typing import Optional

from arm_kinematics.motion.lin import PathTrajectory
from arm_kinematics.motion.trajectory import MotionLimits, Trajectory
import numpy as np

# Times the stopping stretch is grown to find its deceleration.
STOP_ITERATIONS = 8
# Path samples on the stretch at which the deceleration's bound is evaluated.
STOP_SAMPLES = 32


class Remainder:
    """
    The rest of a trajectory from ``start`` [s] on, its times counted from there.

    ``hold``: none of the rest, only its state at ``start`` (duration 0): a motion not moving
    at that instant stays where it is.
    """

    def __init__(self, trajectory: Trajectory, start: float, hold: bool = False) -> None:
        self.trajectory, self.start = trajectory, start
        self.duration = 0.0 if hold else max(trajectory.duration - start, 0.0)

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Return q (N, 5) at times (N,) [s] after ``start``."""
        return self.trajectory.positions(np.asarray(times, dtype=float) + self.start)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q, qd, qdd (N, 5) at times (N,) [s] after ``start``."""
        return self.trajectory.sample(np.asarray(times, dtype=float) + self.start)


def stop_along(trajectory: Trajectory, time: float,
               limits: MotionLimits) -> Optional[Trajectory]:
    """
    Return the motion from ``trajectory``'s state at ``time`` [s] to rest along its path.

    ``trajectory``: a PTP or LIN trajectory (one with ``path`` and ``path_state``); ``limits``:
    those to decelerate within (the motion's planning limits). None when the state cannot be
    brought to rest within the acceleration limits (a joint's path curvature alone needs more
    than its limit at this speed).
    """
    path = trajectory.path
    time = min(max(float(time), 0.0), trajectory.duration)
    s0, sd0, _ = (float(v[0]) for v in trajectory.path_state(np.array([time])))
    if sd0 <= 0.0 or time >= trajectory.duration:
        return Remainder(trajectory, min(time, trajectory.duration), hold=True)
    end, rate = s0, None
    for _ in range(STOP_ITERATIONS):
        stretch = np.linspace(s0, min(end, 1.0), STOP_SAMPLES)
        _, first, second = path.derivatives(stretch)
        room = limits.acceleration - np.abs(second).max(axis=0) * sd0 * sd0
        if np.any(room <= 0.0):
            return None
        slope = np.abs(first).max(axis=0)
        moving = slope > 0.0
        rate = float(np.min(room[moving] / slope[moving])) if moving.any() else np.inf
        reach = s0 + sd0 * sd0 / (2.0 * rate)
        if reach >= 1.0:
            return Remainder(trajectory, time)      # its own end comes first
        if reach <= end:
            break
        end = reach
    else:
        return None
    return PathTrajectory(path, np.array((s0, reach)), np.array((sd0, 0.0)), np.array((-rate,)))
