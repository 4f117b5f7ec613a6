"""
System identification benchmark: fit time at 5 joints x 1e6 samples and the bag read rate.

Figures, not asserts. What is measured, in one process:

* Fit: :func:`arm_kinematics.identification.per_joint.fit_log` on FIT_SAMPLES samples (1 kHz)
  of the mock's exact response to a Fourier excitation, all five joints, with the velocity in the
  log and without it (differentiated), and with Coulomb or robust (Huber) fitting on top. Wall
  time is the best of FIT_RUNS runs (other processes share this machine), CPU time that run's
  process time; goal FIT_GOAL seconds for the plain fit.
* Rigid body: :func:`~arm_kinematics.identification.rigid_body.fit_rigid_body` on an arm off
  its nominal inertials at the issue's noise, its accuracy on an unseen motion, the consistent
  fit beside it, and 10 min at 1 kHz with its peak memory (:func:`rigid_body_rows`).
* Bags: BAG_SAMPLES JointState messages written by :func:`arm_kinematics.logs.joint_log.write_bag`
  to a temporary rosbag2 in each storage format, then read back by :func:`read_bag`; samples per
  second of wall time, best of BAG_RUNS reads, and of the write.

``python bench/sysid_bench.py`` runs it alone; bench/run.py runs it when its MODULES lists
``sysid_bench``.
"""

from __future__ import annotations

import os
import pathlib
import tempfile
import time
from typing import Callable

from arm_kinematics.dynamics.per_joint import load_dynamics
from arm_kinematics.identification import per_joint as idf
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.logs.joint_log import read_bag, write_bag
from reference import excitation_log

FIT_SAMPLES = 1_000_000
FIT_RATE = 1000.0         # [Hz]
FIT_RUNS = 3
FIT_GOAL = 2.0            # [s] for 5 joints x FIT_SAMPLES, plain least squares
RIGID_SHORT_GOAL = 2.0    # [s] rigid-body fit of 64 s at 200 Hz
RIGID_LONG_GOAL = 20.0    # [s] rigid-body fit of 10 min at 1 kHz
PREDICTION_GOAL = 0.005   # RMSE / RMS of an unseen motion, joints carrying >= CARRYING
CARRYING = 0.05           # [N m] RMS
VELOCITY_NOISE = 0.02     # [rad/s] on a logged velocity (issue 18: Coulomb at reversals)
BAG_SAMPLES = 100_000
BAG_RUNS = 2
EXCITATION_SEED = 1


def best_of(function: Callable[[], object], runs: int) -> tuple[float, float, object]:
    """Best wall time [s] of ``runs`` calls, that call's CPU time [s], and its result."""
    best = (float('inf'), 0.0, None)
    for _ in range(runs):
        wall, cpu = time.perf_counter(), time.process_time()
        result = function()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if wall < best[0]:
            best = (wall, cpu, result)
    return best


def fit_rows() -> list[tuple[str, float, float, str]]:
    """(case, wall s, cpu s, note) of each fit at FIT_SAMPLES samples."""
    dynamics = load_dynamics()
    excitation = fourier_excitation(dynamics=dynamics, seed=EXCITATION_SEED)
    seconds = FIT_SAMPLES / FIT_RATE
    rows = []
    for velocity in (True, False):
        log = excitation_log(excitation, dynamics, rate=FIT_RATE, seconds=seconds,
                             position_noise=1e-4, effort_noise=1e-3, velocity=velocity)
        source = 'velocity logged' if velocity else 'velocity differentiated'
        for label, options, runs in (('ls', {}, FIT_RUNS), ('ls coulomb', {'coulomb': True}, 1),
                                     ('ls robust', {'robust': True}, 1)):
            wall, cpu, result = best_of(lambda: idf.fit_log(log, **options), runs)
            worst = max(abs(fit['inertia'].value / dynamics.inertia[j] - 1)
                        for j, fit in enumerate(result.joints))
            note = f'largest I error {worst:.1e}'
            if label == 'ls':
                note += f'; goal <= {FIT_GOAL:g} s {"met" if wall <= FIT_GOAL else "NOT met"}'
            rows.append((f'{label}, {source}', wall, cpu, note))
    return rows


def rigid_body_rows() -> list[tuple[str, float, float, str]]:
    """
    (case, wall s, cpu s, note) of the whole arm's fit: the issue's goals.

    An arm off its nominal inertials (RIGID_TRUTH), its exact response to the whole arm's
    excitation with the issue's noise: 64 s at 200 Hz (goal RIGID_SHORT_GOAL s; the unseen
    per-joint excitation predicted within PREDICTION_GOAL of each carrying joint's torque RMS,
    against the noiseless truth; the consistent fit within 1.2x the unconstrained; the same
    logs with a velocity column VELOCITY_NOISE off, whose sign must not decide Coulomb's at
    reversals, issue 18), and 10 min at 1 kHz (goal RIGID_LONG_GOAL s; peak memory of the
    fit by tracemalloc).
    """
    import tracemalloc

    import numpy as np

    from arm_kinematics.identification import rigid_body as rb
    from arm_kinematics.identification.excitation import whole_arm_excitation
    from reference import rigid_body_log

    truth = rigid_truth()
    design = whole_arm_excitation(seed=0)
    unseen = fourier_excitation(dynamics=load_dynamics(), seed=2)
    noise = {'position_noise': 2e-5, 'effort_noise': 3e-3}
    log, _ = rigid_body_log(design, truth, rate=200.0, seconds=64.0, seed=11, **noise)
    test, true_torque = rigid_body_log(unseen, truth, rate=200.0, seconds=64.0, seed=12, **noise)
    speed = unseen.evaluate(test.times)[1]

    def errors(fit, test=test) -> np.ndarray:
        predicted = rb.predict_log(fit, test)
        out = []
        for j in range(predicted.shape[1]):
            rows = np.isfinite(predicted[:, j]) & (np.abs(speed[:, j]) > rb.SIGN_VELOCITY)
            out.append(np.sqrt(np.mean((predicted[rows, j] - true_torque[rows, j]) ** 2))
                       / np.sqrt(np.mean(true_torque[rows, j] ** 2)))
        return np.array(out)

    carrying = np.sqrt(np.mean(true_torque ** 2, axis=0)) >= CARRYING
    rows = []
    wall, cpu, fit = best_of(lambda: rb.fit_rigid_body(log), FIT_RUNS)
    free = errors(fit)
    worst = float(free[carrying].max())
    rows.append(('rigid-body, 64 s at 200 Hz', wall, cpu,
                 f'unseen RMSE/RMS {" ".join(f"{e:.2%}" for e in free)}; goals <= '
                 f'{RIGID_SHORT_GOAL:g} s {_met(wall <= RIGID_SHORT_GOAL)}, <= '
                 f'{PREDICTION_GOAL:.1%} {_met(worst <= PREDICTION_GOAL)}'))
    measured = {**noise, 'velocity': True, 'velocity_noise': VELOCITY_NOISE}
    noisy, _ = rigid_body_log(design, truth, rate=200.0, seconds=64.0, seed=11, **measured)
    wall, cpu, fit = best_of(lambda: rb.fit_rigid_body(noisy), 1)
    worst_joints = errors(fit, rigid_body_log(unseen, truth, rate=200.0, seconds=64.0, seed=12,
                                              **measured)[0])
    rows.append((f'rigid-body, a velocity column {VELOCITY_NOISE:g} rad/s off', wall, cpu,
                 f'unseen RMSE/RMS {" ".join(f"{e:.2%}" for e in worst_joints)}; goal <= '
                 f'{PREDICTION_GOAL:.1%} '
                 f'{_met(float(worst_joints[carrying].max()) <= PREDICTION_GOAL)}'))
    wall, cpu, consistent = best_of(lambda: rb.fit_rigid_body(log, consistent=True), 1)
    ratio = float(np.max(errors(consistent)[carrying] / free[carrying]))
    rows.append(('rigid-body --consistent, 64 s at 200 Hz', wall, cpu,
                 f'error / unconstrained <= {ratio:.3f}; goal <= 1.2 {_met(ratio <= 1.2)}'))
    long_log, _ = rigid_body_log(design, truth, rate=1000.0, seconds=600.0, seed=13, **noise)
    tracemalloc.start()
    wall, cpu, _ = best_of(lambda: rb.fit_rigid_body(long_log), 1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    log_bytes = long_log.position.nbytes + long_log.effort.nbytes + long_log.times.nbytes
    rows.append(('rigid-body, 10 min at 1 kHz', wall, cpu,
                 f'peak memory of the fit {peak / 2 ** 20:.0f} MiB (the log itself '
                 f'{log_bytes / 2 ** 20:.0f} MiB); goal <= {RIGID_LONG_GOAL:g} s '
                 f'{_met(wall <= RIGID_LONG_GOAL)}'))
    return rows


def rigid_truth():
    """Return the benchmark's arm: the nominal one, masses, COMs, inertias, friction changed."""
    from arm_kinematics.core.inertials import nominal_inertials

    nominal = nominal_inertials()
    return nominal.replace(
        mass=tuple(m * f for m, f in zip(nominal.mass, (1.1, 0.9, 1.2, 0.85, 1.05))),
        com=tuple((x + 0.01, y - 0.005, z + 0.004) for x, y, z in nominal.com),
        inertia=tuple(tuple(1.3 * v for v in row) for row in nominal.inertia),
        friction=(0.03, 0.05, 0.02, 0.01, 0.005))


def _met(ok: bool) -> str:
    return 'met' if ok else 'NOT met'


def bag_rows() -> list[tuple[str, float, float]]:
    """(storage, write samples/s, read samples/s) of BAG_SAMPLES JointState messages."""
    dynamics = load_dynamics()
    excitation = fourier_excitation(dynamics=dynamics, seed=EXCITATION_SEED)
    log = excitation_log(excitation, dynamics, rate=FIT_RATE,
                         seconds=BAG_SAMPLES / FIT_RATE)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for storage in ('mcap', 'sqlite3'):
            path = pathlib.Path(folder) / storage
            start = time.perf_counter()
            write_bag(log, path, storage=storage)
            write = time.perf_counter() - start
            read, _, back = best_of(lambda: read_bag(path), BAG_RUNS)
            assert len(back) == BAG_SAMPLES
            rows.append((storage, BAG_SAMPLES / write, BAG_SAMPLES / read))
    return rows


def main() -> None:
    """Run the sysid benchmark and print its tables."""
    start = time.perf_counter()
    print('== System identification benchmark (bench/sysid_bench.py) ==')
    print(f'{os.cpu_count()} CPUs, load average '
          + ' '.join(f'{load:.2f}' for load in os.getloadavg()))
    print(f'{"fit, 5 joints x " + format(FIT_SAMPLES, ",") + " samples":<52}{"wall s":>8}'
          f'{"cpu s":>8}  note')
    for case, wall, cpu, note in fit_rows() + rigid_body_rows():
        print(f'{case:<52}{wall:>8.2f}{cpu:>8.2f}  {note}')
    print(f'{"rosbag2, " + format(BAG_SAMPLES, ",") + " JointState messages":<52}'
          f'{"write/s":>10}{"read/s":>10}')
    for storage, write, read in bag_rows():
        print(f'{storage:<52}{write:>10.3g}{read:>10.3g}')
    print(f'wall: best of {FIT_RUNS} runs (plain ls; 1 run otherwise), cpu: the process time '
          f'of that run. Took {time.perf_counter() - start:.0f} s.')


if __name__ == '__main__':
    main()
