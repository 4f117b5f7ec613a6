"""
Real logs' timing: jitter and holes do not cut a log, derivatives on the true timestamps.

The differentiator is exact for polynomials up to its order whatever the spacing, centred in
the interior and one-sided at the ends; the rigid-body fit and its prediction use it, so a log
with +-20 % jitter and holes of up to 10 samples is fitted and predicted at every sample.
"""

import csv

from arm_kinematics.cli.main import main
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.identification import model_file, rigid_body as rb, timing
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.identification.filters import (
    sample_states, savgol_kernel, SG_ORDER, split_segments)
from arm_kinematics.logs.joint_log import JointLog, write_csv
import numpy as np
import pytest
from rigid_logs import ARM, CARRYING, NAMES, PREDICTION_GOAL, TRUE

RATE = 1000.0                 # [Hz] the jittered logs' nominal rate
JITTER = 0.2                  # each stamp within +-20 % of a step of its even place
HOLES = ((1500, 10), (4200, 7), (7000, 9), (9100, 10))   # (first missing sample, count)
EXACT = 1e-7                  # relative error of an exact polynomial derivative (rounding)


def jittered_times(count, seed, holes=HOLES, rate=RATE):
    """Stamps i / rate + U(-JITTER, JITTER) / rate with the holes' samples missing."""
    rng = np.random.default_rng(seed)
    times = (np.arange(count) + rng.uniform(-JITTER, JITTER, count)) / rate
    keep = np.ones(count, bool)
    for first, missing in holes:
        keep[first:first + missing] = False
    return times[keep]


def polynomial(times, seed, order=SG_ORDER):
    """Return q, qd, qdd (N, 2) of two random polynomials of degree ``order`` at ``times``."""
    rng = np.random.default_rng(seed)
    out = [[], [], []]
    for _ in range(2):
        c = rng.normal(size=order + 1)
        x = times - times.mean()
        for d in range(3):
            out[d].append(np.polyval(np.polyder(c, d), x))
    return [np.column_stack(values) for values in out]


def test_jitter_and_holes_of_up_to_ten_samples_do_not_cut_a_log():
    times = jittered_times(10_000, seed=0)
    assert split_segments(times, timing.HOLE_GAP_FACTOR) == [slice(0, len(times))]
    longer = jittered_times(10_000, seed=0, holes=((5000, timing.HOLE_SAMPLES + 2),))
    assert len(split_segments(longer, timing.HOLE_GAP_FACTOR)) == 2


@pytest.mark.parametrize('window', [0.2, 0.05])
def test_derivatives_are_exact_for_polynomials_under_jitter_and_across_holes(window):
    """Every sample, ends included (one-sided there), exact for degree <= the order."""
    times = jittered_times(10_000, seed=1)
    q, qd, qdd = polynomial(times, seed=2)
    estimates = timing.log_states(times, q, None, window, SG_ORDER)
    for estimate, truth in zip(estimates, (q, qd, qdd)):
        assert np.isfinite(estimate).all()
        np.testing.assert_allclose(estimate, truth, rtol=0, atol=EXACT * np.abs(truth).max())


def test_sample_states_differentiate_a_log_with_a_dropped_sample_on_its_true_times():
    """
    sample_states (per-joint predictions) does not take an uneven stretch for an even grid.

    A dropped sample leaves a step of two inside a stretch (no gap at GAP_FACTOR 3): the
    estimates stay exact for a polynomial wherever a whole window fits, NaN only at the ends.
    """
    times = np.delete(np.arange(2000) / 100.0, [700, 1300])
    q, qd, qdd = polynomial(times, seed=7)
    log = JointLog(times, ('a', 'b'), q, None, np.zeros_like(q))
    estimates = sample_states(log, window=0.2)
    inner = slice(10, len(times) - 10)             # half a 0.2 s window at 100 Hz
    for estimate, truth in zip(estimates, (q, qd, qdd)):
        assert np.isnan(estimate[:10]).all() and np.isnan(estimate[-10:]).all()
        np.testing.assert_allclose(estimate[inner], truth[inner], rtol=0,
                                   atol=EXACT * np.abs(truth).max())


def test_the_fits_window_centres_are_exact_on_true_times():
    times = jittered_times(3000, seed=3)
    q, qd, qdd = polynomial(times, seed=4)
    half, step = 100, 12
    got_q, got_qd, got_qdd, (smoothed,) = timing.centre_states(times, q, [qd], half, step,
                                                               SG_ORDER)
    centres = half + step * np.arange(len(got_q))
    assert len(got_q) == (len(times) - 2 * half - 1) // step + 1
    for estimate, truth in zip((got_q, got_qd, got_qdd, smoothed),
                               (q, qd, qdd, qd)):
        np.testing.assert_allclose(estimate, truth[centres], rtol=0,
                                   atol=EXACT * np.abs(truth).max())


def test_on_an_even_grid_the_weights_are_the_classic_kernel():
    dt, half = 1e-3, 20
    times = np.arange(2 * half + 1) * dt
    weights = timing.polynomial_weights(times[None], times[half:half + 1], SG_ORDER)
    for d in range(3):
        kernel = savgol_kernel(half, SG_ORDER, d, dt)
        np.testing.assert_allclose(weights[d, 0], kernel, rtol=0,
                                   atol=1e-9 * np.abs(kernel).max())


def test_a_segment_shorter_than_the_window_is_one_window_of_its_samples():
    times = np.arange(30) / RATE
    q, qd, qdd = polynomial(times, seed=5)
    estimates = timing.log_states(times, q, None, 0.2, SG_ORDER)
    np.testing.assert_allclose(estimates[2], qdd, rtol=0, atol=EXACT * np.abs(qdd).max())
    few = timing.log_states(times[:timing.min_samples(SG_ORDER) - 1],
                            q[:timing.min_samples(SG_ORDER) - 1], None, 0.2, SG_ORDER)
    assert np.isnan(few[0]).all()


def arm_log(excitation, times, seed, effort_noise=1e-3, position_noise=2e-5):
    """Return the rigid arm (TRUE) at the stamps: exact motion, RNEA + friction, noise."""
    q, qd, qdd = excitation.evaluate(times)
    body = RigidBodyArm(ARM, TRUE)
    tau = np.array([body.inverse_dynamics(*state) for state in zip(q, qd, qdd)])
    tau += body.friction(qd)
    rng = np.random.default_rng(seed)
    log = JointLog(times, tuple(NAMES), q + position_noise * rng.standard_normal(q.shape), None,
                   tau + effort_noise * rng.standard_normal(tau.shape))
    return log, tau, qd


@pytest.fixture(scope='module')
def jittered_logs():
    training, unseen = (fourier_excitation(seed=s) for s in (1, 2))
    return (arm_log(training, jittered_times(30_000, seed=6, holes=HOLES * 3), seed=1),
            arm_log(unseen, jittered_times(10_000, seed=7), seed=2))


def test_a_jittered_log_with_holes_is_fitted_and_predicted_at_every_sample(jittered_logs):
    (train, _, _), (test, truth, velocity) = jittered_logs
    fit = rb.fit_rigid_body(train)
    assert not any('gap' in w for w in fit.warnings), fit.warnings
    predicted = rb.predict_log(fit, test)
    assert np.isfinite(predicted).mean() >= 0.95
    assert np.isfinite(predicted).all()
    inner = slice(100, -100)            # the ends are one-sided: noisier, not wrong
    for j, name in enumerate(NAMES):
        rms = np.sqrt(np.mean(truth[inner, j] ** 2))
        if rms < CARRYING:
            continue
        moving = np.abs(velocity[inner, j]) > rb.SIGN_VELOCITY
        error = np.sqrt(np.mean((predicted[inner, j] - truth[inner, j])[moving] ** 2))
        print(f'{name}: {error / rms:.3%} of its RMS')
        assert error / rms < PREDICTION_GOAL, name


def test_sysid_predict_writes_one_row_of_plain_numbers_per_sample(jittered_logs, tmp_path,
                                                                  capsys):
    (train, _, _), (test, _, _) = jittered_logs
    saved, log, out = tmp_path / 'm.yaml', tmp_path / 'test.csv', tmp_path / 'predicted.csv'
    model_file.save_model(saved, model_file.from_fit(rb.fit_rigid_body(train.rows(
        slice(0, 12_000)))))
    write_csv(test, log)
    assert main(['sysid', 'predict', str(saved), str(log), '--csv', str(out)]) == 0
    with open(out, newline='') as text:
        rows = list(csv.reader(text))
    assert rows[0] == ['time'] + [f'{j}_effort' for j in NAMES]
    values = np.array([[float(v) for v in row] for row in rows[1:]])
    assert values.shape == (len(test), 1 + len(NAMES))
    np.testing.assert_array_equal(values[:, 0], test.times)
    assert np.isfinite(values).mean() >= 0.95
