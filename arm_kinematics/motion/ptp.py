"""
PTP: a joint-space move from rest to rest, every joint starting and stopping together.

It is time-optimal under the velocity and acceleration limits (and the jerk limits when set),
planned with Ruckig (Berscheid and Kröger, "Jerk-limited real-time trajectory generation with
arbitrary target states", RSS 2021). Ruckig gives each joint a profile of at most seven phases
of constant jerk (with unlimited jerk: constant acceleration, accelerate-cruise-decelerate),
the slowest joint's duration for all, and with ``Synchronization.Phase`` every joint's profile
the slowest one's, scaled: the joints move on the straight line from start to goal in joint
space (:class:`JointLine`), which a stop can follow back to rest. The slowest joint keeps some
limit active at every instant.

Ruckig knows no torques: the planner (:mod:`~arm_kinematics.motion.planner`) checks the effort
afterwards on the rigid-body model and plans again with lower acceleration limits where the
motion needs more.
"""

from __future__ import annotations

from typing import Sequence

from arm_kinematics.motion.trajectory import MotionLimits
import numpy as np
import ruckig

JOINTS = 5


class JointLine:
    """
    The straight joint-space path q(s) = start + s (goal - start), s in [0, 1] [rad].

    The path interface of :class:`~arm_kinematics.motion.lin.LinePath`: ``positions`` and
    ``derivatives``, ``dense_s`` and ``dense_q`` (its two ends).
    """

    def __init__(self, start: np.ndarray, goal: np.ndarray) -> None:
        self.start, self.step = start, goal - start
        self.dense_s = np.array((0.0, 1.0))
        self.dense_q = np.array((start, goal))

    def positions(self, s: np.ndarray) -> np.ndarray:
        """Return q(s) (N, 5) [rad]."""
        return self.start + np.asarray(s, dtype=float)[:, None] * self.step

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q(s), q'(s), q''(s), each (N, 5)."""
        s = np.asarray(s, dtype=float)
        return (self.positions(s), np.broadcast_to(self.step, (len(s), JOINTS)),
                np.zeros((len(s), JOINTS)))


class RuckigTrajectory:
    """
    A Ruckig trajectory evaluated in closed form on whole time grids.

    Per joint, phase k of the profile starts at ``starts[j, k]`` [s] with position ``p``,
    velocity ``v``, acceleration ``a`` and constant jerk ``jerk`` (8 boundaries: the last one
    the end state, held afterwards).
    """

    def __init__(self, trajectory: ruckig.Trajectory, q_start: np.ndarray) -> None:
        self.duration = float(trajectory.duration)
        profiles = trajectory.profiles[0]
        for profile in profiles:
            if profile.brake.duration > 0.0 or profile.accel.duration > 0.0:
                raise ValueError('PTP trajectories start at rest (no brake profile)')
        self.starts = np.array([np.concatenate(([0.0], np.cumsum(p.t))) for p in profiles])
        self.p = np.array([p.p for p in profiles])
        self.v = np.array([p.v for p in profiles])
        self.a = np.array([p.a for p in profiles])
        self.jerk = np.array([list(p.j) + [0.0] for p in profiles])
        self.q_start = q_start
        self.path = JointLine(q_start, self.p[:, 7])
        # The joint that moves farthest carries the path parameter (phase synchronised).
        self._lead = int(np.argmax(np.abs(self.path.step)))

    def path_state(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return s, ds/dt, d2s/dt2 (N,) on :attr:`path` at times (N,) [s]."""
        q, qd, qdd = self.sample(times)
        step = self.path.step[self._lead]
        if step == 0.0:
            zeros = np.zeros(len(q))
            return zeros, zeros, zeros
        return ((q[:, self._lead] - self.q_start[self._lead]) / step, qd[:, self._lead] / step,
                qdd[:, self._lead] / step)

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Return q (N, 5) at times (N,) [s]."""
        return self.sample(times)[0]

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return q, qd, qdd (N, 5) at times (N,) [s]."""
        times = np.clip(np.asarray(times, dtype=float), 0.0, self.duration)
        # Phase of each (time, joint): how many of the joint's phase starts lie at or before it.
        phase = np.minimum((times[:, None, None] >= self.starts[None, :, 1:]).sum(axis=2), 7)
        joint = np.broadcast_to(np.arange(JOINTS), phase.shape)
        tau = times[:, None] - self.starts[joint, phase]
        p, v, j = self.p[joint, phase], self.v[joint, phase], self.jerk[joint, phase]
        a = np.where(phase == 7, 0.0, self.a[joint, phase])
        q = p + tau * (v + tau * (a / 2.0 + tau * j / 6.0))
        qd = v + tau * (a + tau * j / 2.0)
        return q, qd, a + tau * j


class PtpPlanner:
    """Ruckig, set up once for the arm's five joints (offline: no control cycle)."""

    def __init__(self) -> None:
        self._ruckig = ruckig.Ruckig(JOINTS)
        self._input = ruckig.InputParameter(JOINTS)
        self._output = ruckig.Trajectory(JOINTS)

    def plan(self, q_start: Sequence[float], q_goal: Sequence[float],
             limits: MotionLimits) -> RuckigTrajectory:
        """
        Return the time-optimal synchronised trajectory from q_start to q_goal (5,) [rad].

        Both ends at rest. ``limits``' velocity, acceleration and jerk are the bounds (already
        with the planning margin). ValueError if Ruckig refuses the input.
        """
        start, goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        motion = self._input
        motion.current_position, motion.target_position = start.tolist(), goal.tolist()
        motion.current_velocity = motion.current_acceleration = [0.0] * JOINTS
        motion.target_velocity = motion.target_acceleration = [0.0] * JOINTS
        motion.max_velocity = limits.velocity.tolist()
        motion.max_acceleration = limits.acceleration.tolist()
        motion.max_jerk = ([float('inf')] * JOINTS if limits.jerk is None
                           else limits.jerk.tolist())
        motion.synchronization = ruckig.Synchronization.Phase
        result = self._ruckig.calculate(motion, self._output)
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise ValueError(f'ruckig refused the motion: {result}')
        return RuckigTrajectory(self._output, start)
