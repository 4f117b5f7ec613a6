"""
A real arm, the Staubli TX40 (the cut in test/data/, FIGAROH's data; NOTICE there).

Fitted on 0-5.5 s with its transmission (the coupled wrist) and the defaults, the rigid-body
model predicts 5.5-7.5 s within FIGAROH's published pipeline on every joint, scored as the
dataset's README scores it: RMS error over RMS torque on 5.6-7.4 s against the measured torque
low-passed at 25 Hz. ``make bench`` prints the figures (bench/tx40_bench.py); the consistent
fit is test_consistent.py's.
"""

import pathlib

from arm_kinematics.identification import rigid_body as rb, transmission as tr
from arm_kinematics.logs.joint_log import read_csv
import numpy as np
import pytest
import scipy.signal

DATA = pathlib.Path(__file__).resolve().parent / 'data'
FIGAROH = np.array([0.075, 0.066, 0.128, 0.120, 0.396, 0.262])


@pytest.mark.slow
def test_the_tx40_is_predicted_within_figarohs_published_pipeline():
    log = read_csv(DATA / 'staubli_tx40.csv')
    model = rb.urdf_model(DATA / 'tx40_mdh_modified.urdf')
    transmission = tr.load_yaml(DATA / 'staubli_tx40_transmission.yaml')
    fit = rb.fit_rigid_body(log.rows(log.times < 5.5), model, transmission=transmission)
    held = (log.times >= 5.5) & (log.times < 7.5)
    predicted = rb.predict_log(fit, log.rows(held), model)
    b, a = scipy.signal.butter(4, 25.0, fs=1.0 / np.median(np.diff(log.times)))
    reference = scipy.signal.filtfilt(b, a, log.effort, axis=0)[held]
    times = log.times[held]
    scored = (times >= 5.6) & (times <= 7.4)
    good = scored & np.all(np.isfinite(predicted), axis=1)
    assert good.sum() >= 0.95 * scored.sum()
    error = np.sqrt(np.mean((predicted[good] - reference[good]) ** 2, axis=0))
    ratio = error / np.sqrt(np.mean(reference[good] ** 2, axis=0))
    print('\nTX40 held-out error / RMS per joint: '
          + ' / '.join(f'{100 * r:.1f} %' for r in ratio) + ' (FIGAROH '
          + ' / '.join(f'{100 * r:.1f}' for r in FIGAROH) + ')')
    assert np.all(ratio <= FIGAROH), ratio
    assert fit.settings['window'] < rb.SG_WINDOW     # chosen from the noisy, fast data
    terms = {t['name']: t for t in rb.drive_report(fit)}
    assert set(terms['motor_6.armature']['reflected']) == {'joint_5', 'joint_6'}
