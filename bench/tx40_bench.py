"""
The Staubli TX40, a real arm: the rigid-body model's held-out error beside FIGAROH's.

On the cut the package ships (test/data/staubli_tx40.csv, 2.5 kHz, joint side; NOTICE there),
as a user would: ``sysid fit`` of 0-5.5 s with ``--model rigid-body --urdf
tx40_mdh_modified.urdf --transmission staubli_tx40_transmission.yaml`` and the defaults, then
``sysid predict`` of 5.5-7.5 s. The score, per joint: RMS of the error over the RMS of the
torque on 5.6-7.4 s, against the measured torque low-passed at REFERENCE_HZ (4th-order
Butterworth, zero phase), as the dataset's README measured FIGAROH's published pipeline
(FIGAROH). Also the share of rows with a prediction and the fit's choices (window, friction),
and the same with ``--consistent`` (issue 18: at most CONSISTENT_COST times the plain fit's).

``python bench/tx40_bench.py`` runs it alone; bench/run.py runs it when its MODULES lists
``tx40_bench``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import pathlib
import tempfile
import time

from arm_kinematics.cli.main import main as cli
from arm_kinematics.logs.joint_log import read_csv, write_csv
import numpy as np
import scipy.signal

DATA = pathlib.Path(__file__).resolve().parent.parent / 'test' / 'data'
LOG = DATA / 'staubli_tx40.csv'
URDF = DATA / 'tx40_mdh_modified.urdf'
TRANSMISSION = DATA / 'staubli_tx40_transmission.yaml'
FIT_END, PREDICT_END = 5.5, 7.5          # [s]
SCORED = (5.6, 7.4)                      # [s]
REFERENCE_HZ = 25.0
REFERENCE_ORDER = 4
FIGAROH = (0.075, 0.066, 0.128, 0.120, 0.396, 0.262)   # its published pipeline, same score
CONSISTENT_COST = 1.1    # the consistent fit's held-out error at most this times the plain one's


def measure(folder: pathlib.Path, *options: str) -> dict:
    """Fit (with ``options``) and predict through the CLI in ``folder``; return the figures."""
    log = read_csv(LOG)
    train, held = folder / 'train.csv', folder / 'held.csv'
    write_csv(log.rows(log.times < FIT_END), train)
    write_csv(log.rows((log.times >= FIT_END) & (log.times < PREDICT_END)), held)
    saved, predicted = folder / 'tx40.yaml', folder / 'predicted.csv'
    out = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out):
        code = cli(['sysid', 'fit', str(train), '--model', 'rigid-body', '--urdf', str(URDF),
                    '--transmission', str(TRANSMISSION), '--save', str(saved), '--json',
                    *options])
    fit_s = time.perf_counter() - start
    if code != 0:
        raise RuntimeError(f'sysid fit exited {code}')
    fit = json.loads(out.getvalue())
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli(['sysid', 'predict', str(saved), str(held), '--csv', str(predicted)])
    if code != 0:
        raise RuntimeError(f'sysid predict exited {code}')
    with open(predicted, newline='') as text:
        rows = np.array([[float(v) for v in row] for row in list(csv.reader(text))[1:]])
    return {'fit_s': fit_s, 'settings': fit['settings'], 'warnings': fit['warnings'],
            'base': len(fit['base_parameters']), **score(log, rows)}


def score(log, rows: np.ndarray) -> dict:
    """Per joint the held-out error ratio against the low-passed torque, and rows predicted."""
    rate = 1.0 / float(np.median(np.diff(log.times)))
    b, a = scipy.signal.butter(REFERENCE_ORDER, REFERENCE_HZ, fs=rate)
    reference = scipy.signal.filtfilt(b, a, log.effort, axis=0)
    held = (log.times >= FIT_END) & (log.times < PREDICT_END)
    times, predicted, reference = rows[:, 0], rows[:, 1:], reference[held]
    scored = (times >= SCORED[0]) & (times <= SCORED[1])
    good = scored & np.all(np.isfinite(predicted), axis=1)
    error = np.sqrt(np.mean((predicted[good] - reference[good]) ** 2, axis=0))
    rms = np.sqrt(np.mean(reference[good] ** 2, axis=0))
    return {'ratio': error / rms, 'predicted': float(good.sum() / scored.sum()),
            'rows': len(rows), 'samples': int(held.sum())}


def main() -> None:
    """Measure and print the table."""
    with tempfile.TemporaryDirectory() as folder:
        figures = measure(pathlib.Path(folder))
        consistent = measure(pathlib.Path(folder), '--consistent')
    settings = figures['settings']
    print('Staubli TX40 (real arm, test/data cut at 2.5 kHz): rigid-body fit 0-5.5 s, '
          f'predicted 5.5-7.5 s, error RMS / RMS on {SCORED[0]}-{SCORED[1]} s against the '
          f'measured torque low-passed at {REFERENCE_HZ:g} Hz')
    print(f'  fit {figures["fit_s"]:.1f} s, {figures["base"]} base parameters, window '
          f'{settings["window"]:g} s, Coulomb reversal {settings["friction_velocity"]:g} rad/s; '
          f'{figures["rows"]} rows for {figures["samples"]} samples, '
          f'{figures["predicted"]:.1%} predicted')
    print('  joint     ' + ''.join(f'{k:>8}' for k in range(1, 7)))
    print('  package   ' + ''.join(f'{100 * r:7.1f}%' for r in figures['ratio']))
    print('  FIGAROH   ' + ''.join(f'{100 * r:7.1f}%' for r in FIGAROH))
    beaten = int(np.sum(figures['ratio'] <= np.array(FIGAROH)))
    print(f"  goal: every joint within FIGAROH's: {beaten} of 6")
    cost = consistent['ratio'] / figures['ratio']
    print('  consistent' + ''.join(f'{100 * r:7.1f}%' for r in consistent['ratio']))
    print(f'  --consistent: fit {consistent["fit_s"]:.1f} s; goal: within {CONSISTENT_COST:g}x '
          f"the plain fit's on every joint: {int(np.sum(cost <= CONSISTENT_COST))} of 6 (worst "
          f'{cost.max():.3f}x)')


if __name__ == '__main__':
    main()
