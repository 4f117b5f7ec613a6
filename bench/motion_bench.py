"""
Motion planning benchmark: PTP and LIN planning time, beside Ruckig alone and TOPP-RA alone.

Figures, not asserts. All on the default arm (``config/arm.yaml``), in one process:

* PTP: :meth:`MotionPlanner.ptp` from the IK answer at LINE_START to the one at LINE_END
  (tool down), the fine-grid check after planning included; ``ptp_to`` adds the
  collision-free IK of the target; "ruckig alone" is ``Ruckig.calculate`` on the same motion
  and limits (no trajectory sampling, no check).
* LIN: :meth:`MotionPlanner.lin` along the issue's 0.3 m line from LINE_START to LINE_END at
  pitch pi/2 (dense IK path and its checks, TOPP-RA, the fine-grid check); "toppra alone" is
  ``TOPPRA.compute_parameterization`` on the same path, grid and constraints (built
  beforehand, as the planner caches them), and as toppra is usually used, on a cubic
  ``SplineInterpolator`` through the dense IK samples with toppra's own grid.
* The check after planning alone (:func:`check_trajectory`), for each motion.
* Collision: :meth:`CollisionModel.collides` per configuration on COLLISION_SAMPLES seeded
  random configurations, and :func:`ik_collision_free` per target.

Each row is the median (and the best) of REPEAT timed calls after WARMUP untimed ones. The load
average is printed: on a shared machine the medians move with it, the best less so.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from typing import Callable

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import ik
from arm_kinematics.motion.collision import ik_collision_free
from arm_kinematics.motion.lin import line_path
from arm_kinematics.motion.planner import MotionPlanner
from arm_kinematics.motion.trajectory import check_trajectory
import numpy as np
import ruckig
import toppra.algorithm

SEED = 20261221
LINE_START = (0.30, -0.15, 0.10)
LINE_END = (0.30, 0.15, 0.10)
PITCH = math.pi / 2
REPEAT = 50
WARMUP = 3
COLLISION_SAMPLES = 2000
GOALS_S = {'PTP': 1e-3, 'LIN': 10e-3, 'collision check': 20e-6}


def timed(call: Callable[[], object], repeat: int = REPEAT) -> tuple[float, float]:
    """Return the median and the best time of ``repeat`` calls [s] after WARMUP calls."""
    for _ in range(WARMUP):
        call()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)


def row(name: str, median: float, best: float, goal: str = '') -> str:
    """Return one line of the table: times in ms."""
    return f'{name:<46}{1e3 * median:>10.3f}{1e3 * best:>10.3f}  {goal}'.rstrip()


def verdict(key: str, median: float) -> str:
    """Return 'goal <= X ms: met' or '... missed' for a measured median."""
    goal = GOALS_S[key]
    return f'goal <= {goal * 1e3:g} ms: {"met" if median <= goal else "missed"}'


def main() -> None:
    """Run the motion benchmark and print its table."""
    began = time.perf_counter()
    arm = default_config()
    planner = MotionPlanner(arm)
    q_start, q_goal = ik(LINE_START, arm, PITCH).best, ik(LINE_END, arm, PITCH).best
    print('== Motion planning benchmark (bench/motion_bench.py) ==')
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs; ruckig '
          f'{ruckig.__version__ if hasattr(ruckig, "__version__") else "(no version)"}')
    print(f'{"operation":<46}{"median ms":>10}{"best ms":>10}')
    lines = []

    ptp = planner.ptp(q_start, q_goal)
    median, best = timed(lambda: planner.ptp(q_start, q_goal))
    lines.append(row(f'PTP, checked ({ptp.trajectory.duration:.3f} s motion)', median, best,
                     verdict('PTP', median)))
    median, best = timed(lambda: planner.ptp_to(q_start, LINE_END, PITCH))
    lines.append(row('PTP to a pose (collision-free IK + PTP)', median, best))
    limits, hard = planner.limits()
    otg, motion, output = ruckig.Ruckig(5), ruckig.InputParameter(5), ruckig.Trajectory(5)
    motion.current_position, motion.target_position = q_start.tolist(), q_goal.tolist()
    motion.max_velocity = limits.velocity.tolist()
    motion.max_acceleration = limits.acceleration.tolist()
    median, best = timed(lambda: otg.calculate(motion, output))
    lines.append(row('  ruckig alone (calculate)', median, best))
    median, best = timed(lambda: check_trajectory(ptp.trajectory, hard, planner.dynamics,
                                                  planner.collision))
    lines.append(row(f'  its check ({ptp.report.samples} samples, '
                     f'{ptp.report.collision_checks} collision checks)', median, best))

    lin = planner.lin(q_start, LINE_END, PITCH)
    assert lin.ok, lin.message
    median, best = timed(lambda: planner.lin(q_start, LINE_END, PITCH))
    lines.append(row(f'LIN 0.3 m, checked ({lin.trajectory.duration:.3f} s motion)', median,
                     best, verdict('LIN', median)))
    path = line_path(q_start, LINE_END, PITCH, 0.0, arm)
    constraints = planner.lin_constraints(limits)
    grid = lin.trajectory.grid

    def toppra_alone() -> None:
        toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper='seidel',
                                parametrizer='ParametrizeConstAccel').compute_parameterization(
                                    0.0, 0.0)

    median, best = timed(toppra_alone)
    lines.append(row(f'  toppra alone ({len(grid) - 1} intervals, path cached)', median, best))
    # toppra as usually used: a cubic spline through the dense IK samples, its own grid.
    spline = toppra.SplineInterpolator(path.dense_s, path.dense_q)

    def toppra_spline() -> None:
        toppra.algorithm.TOPPRA(constraints, spline, solver_wrapper='seidel',
                                parametrizer='ParametrizeConstAccel').compute_parameterization(
                                    0.0, 0.0)

    median, best = timed(toppra_spline)
    lines.append(row(f'  toppra on a spline of {len(path.dense_s)} IK samples', median, best))
    median, best = timed(lambda: check_trajectory(lin.trajectory, hard, planner.dynamics,
                                                  planner.collision))
    lines.append(row(f'  its check ({lin.report.samples} samples, '
                     f'{lin.report.collision_checks} collision checks)', median, best))

    rng = np.random.default_rng(SEED)
    configurations = rng.uniform(arm.lower, arm.upper, (COLLISION_SAMPLES, 5))
    model = planner.collision

    def check_all() -> None:
        for q in configurations:
            model.collides(q)

    median, best = timed(check_all, repeat=5)
    median, best = median / COLLISION_SAMPLES, best / COLLISION_SAMPLES
    lines.append(row('collision check, per configuration', median, best,
                     verdict('collision check', median)))
    targets = [(0.3, 0.0, 0.1), (0.2, 0.2, 0.05), (0.1, -0.3, 0.2)]
    median, best = timed(lambda: [ik_collision_free(t, model, PITCH) for t in targets])
    lines.append(row('collision-free IK, per target', median / len(targets),
                     best / len(targets)))
    print('\n'.join(lines))
    print(f'Checks: grid {1e3 * (ptp.trajectory.duration / (ptp.report.samples - 1)):.1f} ms, '
          'finite differences, RNEA effort, conservative-advancement collisions; they count '
          f'toward the planning times. Took {time.perf_counter() - began:.0f} s.')


if __name__ == '__main__':
    main()
