"""
System identification benchmark: fit time at 5 joints x 1e6 samples and the bag read rate.

Figures, not asserts. What is measured, in one process:

* Fit: :func:`arm_kinematics.identification.per_joint.fit_log` on FIT_SAMPLES samples (1 kHz)
  of the mock's exact response to a Fourier excitation, all five joints, with the velocity in the
  log and without it (differentiated), and with Coulomb or robust (Huber) fitting on top. Wall
  time is the best of FIT_RUNS runs (other processes share this machine), CPU time that run's
  process time; goal FIT_GOAL seconds for the plain fit.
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
from arm_kinematics.identification.excitation import excitation_log, fourier_excitation
from arm_kinematics.logs.joint_log import read_bag, write_bag

FIT_SAMPLES = 1_000_000
FIT_RATE = 1000.0         # [Hz]
FIT_RUNS = 3
FIT_GOAL = 2.0            # [s] for 5 joints x FIT_SAMPLES, plain least squares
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
    for case, wall, cpu, note in fit_rows():
        print(f'{case:<52}{wall:>8.2f}{cpu:>8.2f}  {note}')
    print(f'{"rosbag2, " + format(BAG_SAMPLES, ",") + " JointState messages":<52}'
          f'{"write/s":>10}{"read/s":>10}')
    for storage, write, read in bag_rows():
        print(f'{storage:<52}{write:>10.3g}{read:>10.3g}')
    print(f'wall: best of {FIT_RUNS} runs (plain ls; 1 run otherwise), cpu: the process time '
          f'of that run. Took {time.perf_counter() - start:.0f} s.')


if __name__ == '__main__':
    main()
