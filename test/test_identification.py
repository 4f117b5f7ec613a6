"""
System identification: accuracy on simulated logs, honest intervals, bad data named.

Simulated data are exact: q, qd, qdd of a Fourier excitation (or of doc/derivation.md's three
experiments, in closed form) and tau = ArmDynamics.torque, then seeded white noise. The
figures the tests print (pytest -s) are the ones quoted in the sysid reports.
"""

import dataclasses
import json
import math

from arm_kinematics.core.config import default_config
from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
from arm_kinematics.identification import experiments as ex, filters, per_joint as idf
from arm_kinematics.identification.excitation import (
    EXCITATION_ACCELERATION_LIMIT, EXCITATION_MARGIN, fourier_excitation)
from arm_kinematics.logs.joint_log import JointLog, LogError, read_bag, write_bag
import numpy as np
import pytest
from reference import excitation_log

DYNAMICS = load_dynamics()
ARM = default_config()
JOINTS = ARM.joint_names
TRUE = DYNAMICS.as_array()            # (5 joints, 5 parameters), PARAMETER_NAMES order
RATE = 1000.0                         # [Hz]
SECONDS = 60.0
POSITION_NOISE = 1e-4                 # sigma_theta [rad]
EFFORT_NOISE = 1e-3                   # sigma_tau [N m]
NOISELESS_TOLERANCE = 1e-3            # relative, the 0.1 %
NOISY_TOLERANCE = 0.02                # relative, the 2 %
ZERO_TOLERANCE = 1e-6                 # [N m] for parameters whose true value is 0, noiseless
SEED_TABLE = {'G': 0.882, 'B': 0.079994, 'I': 0.052051}   # doc/derivation.md's shoulder figures
# (G is a magnitude there: on this chain the holding torque of the level shoulder is -0.882 N m)
SEED_STEP_TORQUE = 1.0                # doc/derivation.md's T_I [N m]
Z999 = 3.2905267314919255             # two-sided 99.9 % quantile of the normal distribution


@pytest.fixture(scope='module')
def excitation():
    return fourier_excitation(ARM, DYNAMICS, seed=1)


def noisy_log(excitation, seed=0, velocity=False, dynamics=DYNAMICS):
    return excitation_log(excitation, dynamics, rate=RATE, seconds=SECONDS,
                          position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                          velocity=velocity, seed=seed)


def relative_errors(result, true=TRUE, names=PARAMETER_NAMES[:4]):
    """(joints, params) errors: relative where the true value is nonzero, else absolute."""
    out = np.zeros((len(result.joints), len(names)))
    for j, fit in enumerate(result.joints):
        for k, name in enumerate(names):
            error = fit[name].value - true[j, PARAMETER_NAMES.index(name)]
            scale = abs(true[j, PARAMETER_NAMES.index(name)])
            out[j, k] = error / scale if scale else error
    return out


def assert_recovered(result, tolerance, true=TRUE, names=PARAMETER_NAMES[:4],
                     zero_tolerance=ZERO_TOLERANCE):
    for j, fit in enumerate(result.joints):
        for name in names:
            want = true[j, PARAMETER_NAMES.index(name)]
            got = fit[name].value
            limit = tolerance * abs(want) if want else zero_tolerance
            assert abs(got - want) <= limit, (fit.joint, name, got, want)


def experiment_log(dynamics=DYNAMICS, *, rate=RATE, speed=None, step_torque=None, hold=1.0,
                   ramp=0.2, cruise=1.0, rest=0.5, step=0.2, position_noise=0.0,
                   effort_noise=0.0, velocity=True, seed=0):
    """
    Return doc/derivation.md's three experiments on every joint at once, in closed form.

    Hold at q = 0 (label hold); a cosine ramp to ``speed`` [rad/s], ``cruise`` s at it and a
    ramp down (velocity: ramp up and cruise); rest; then from rest tau = G(q) + T_I
    (torque_step): qd = T_I / B (1 - exp(-t B / I)). The hold lasts half a sample more than
    ``hold`` so that the torque step falls between samples, as it does on real hardware.
    """
    w = 0.25 * np.array(ARM.velocity) if speed is None else np.asarray(speed, dtype=float)
    torque = 0.1 * np.array(ARM.effort) if step_torque is None else np.asarray(step_torque)
    inertia, damping = np.array(dynamics.inertia), np.array(dynamics.damping)
    bounds = np.cumsum([0.0, hold + 0.5 / rate, ramp, cruise, ramp, rest, step])
    times = np.arange(int(round(bounds[-1] * rate))) / rate
    piece = np.searchsorted(bounds, times, side='right') - 1
    s = ((times - bounds[piece]) / np.diff(bounds)[np.minimum(piece, 5)])[:, None]
    q, qd, qdd = (np.zeros((len(times), len(w))) for _ in range(3))
    up = w * ramp / 2.0                                  # travel of a ramp [rad]
    cruise_end = up + w * cruise
    ramp_q = w * (s * ramp / 2.0 - ramp * np.sin(np.pi * s) / (2.0 * np.pi))
    ramp_qd = w * (1.0 - np.cos(np.pi * s)) / 2.0
    ramp_qdd = w * np.pi * np.sin(np.pi * s) / (2.0 * ramp)
    for k, (position, speed_k, accel) in {
            1: (ramp_q, ramp_qd, ramp_qdd),
            2: (up + w * s * cruise, w + 0.0 * s, 0.0 * s),
            3: (cruise_end + up - (w * ((1 - s) * ramp / 2.0 - ramp * np.sin(np.pi * (1 - s))
                                        / (2.0 * np.pi))),
                w * (1.0 - np.cos(np.pi * (1 - s))) / 2.0,
                -w * np.pi * np.sin(np.pi * (1 - s)) / (2.0 * ramp)),
            4: (cruise_end + up + 0.0 * s, 0.0 * s, 0.0 * s)}.items():
        rows = piece == k
        q[rows], qd[rows], qdd[rows] = position[rows], speed_k[rows], accel[rows]
    rows = piece == 5
    t = (times[rows] - bounds[5])[:, None]
    decay = np.exp(-t * damping / inertia)
    q[rows] = cruise_end + up + torque / damping * (t - inertia / damping * (1.0 - decay))
    qd[rows] = torque / damping * (1.0 - decay)
    qdd[rows] = torque / inertia * decay
    tau = dynamics.torque(q, qd, qdd)
    labels = np.array(['hold', 'velocity', 'velocity', '', '', 'torque_step'])[piece]
    rng = np.random.default_rng(seed)
    q = q + position_noise * rng.standard_normal(q.shape)
    tau = tau + effort_noise * rng.standard_normal(tau.shape)
    return JointLog(times, JOINTS, q, qd if velocity else None, tau, labels)


# ---------------------------------------------------------------------------------------------
# The differentiator and its filtered equation
# ---------------------------------------------------------------------------------------------

def test_savgol_kernel_is_exact_on_its_polynomials():
    dt, half = 1e-3, 20
    t = np.arange(-half, half + 1) * dt
    for order in (2, 4):
        coefficients = np.arange(1.0, order + 2)
        q = sum(c * t ** k for k, c in enumerate(coefficients))
        assert filters.savgol_kernel(half, order, 1, dt) @ q == pytest.approx(coefficients[1])
        assert filters.savgol_kernel(half, order, 2, dt) @ q == pytest.approx(2 * coefficients[2])


def test_implied_smoother_turns_the_central_difference_into_the_savgol_derivative():
    dt, half = 2e-3, 30
    second = filters.savgol_kernel(half, filters.SG_ORDER, 2, dt)
    smoother = filters.implied_smoother(second, dt)
    q = np.random.default_rng(4).standard_normal(2 * half + 1)
    central = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt ** 2
    assert smoother @ central == pytest.approx(second @ q, rel=1e-9)
    assert smoother.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(smoother, smoother[::-1])


@pytest.mark.parametrize('length, size, step', [(1000, 201, 12), (57, 7, 1), (300, 31, 31),
                                                (40, 41, 3), (205, 201, 16)])
def test_filter_decimate_and_filter_full_match_numpy(length, size, step):
    rng = np.random.default_rng(length)
    x, weights = rng.standard_normal(length), rng.standard_normal(size)
    reference = np.correlate(x, weights, 'valid') if length >= size else np.zeros(0)
    np.testing.assert_allclose(filters.filter_decimate(x, weights, step), reference[::step],
                               atol=1e-12)
    np.testing.assert_allclose(filters.filter_full(x, weights), reference, atol=1e-9)


def test_gaps_split_the_stream():
    times = np.concatenate((np.arange(100) * 0.01, 5.0 + np.arange(50) * 0.01))
    assert filters.split_segments(times) == [slice(0, 100), slice(100, 150)]
    assert filters.split_segments(times, gap_factor=1e9) == [slice(0, 150)]


# ---------------------------------------------------------------------------------------------
# Least squares: accuracy and intervals
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize('velocity', [True, False], ids=['velocity logged', 'differentiated'])
def test_noiseless_log_recovers_every_parameter_within_0_1_percent(excitation, velocity):
    log = excitation_log(excitation, DYNAMICS, rate=RATE, seconds=SECONDS,
                         velocity=velocity)
    result = idf.fit_log(log)
    assert_recovered(result, NOISELESS_TOLERANCE)
    for fit in result.joints:
        assert fit.r2 > 1 - 1e-9 and fit.samples == len(log) and not fit.warnings
        assert all(p.identifiable for p in fit.parameters.values())
    print(f'\nnoiseless LS ({"velocity logged" if velocity else "differentiated"}): largest '
          f'relative error {np.abs(relative_errors(result)[:, :2]).max():.1e} (I, B), '
          f'{np.abs(relative_errors(result)[1:4, 2]).max():.1e} (gc)')


def test_noisy_log_within_2_percent_and_inside_the_95_percent_intervals(excitation):
    """
    The issue's case: every parameter within 2 % and inside its interval.

    20 parameters each inside a calibrated 95 % interval all at once happens only about a third
    of the time (0.95^20), so for this one seed the test asks what a calibrated method gives:
    at most 2 outside the 95 % intervals, none outside the 99.9 % ones; the next test shows the
    coverage over seeds.
    """
    result = idf.fit_log(noisy_log(excitation, seed=0))
    assert_recovered(result, NOISY_TOLERANCE, zero_tolerance=1e-3)
    print('\nnoisy LS (sigma_q 1e-4 rad, sigma_tau 1e-3 N m, 1 kHz, 60 s, qd differentiated):')
    outside = []
    for j, fit in enumerate(result.joints):
        cells = []
        for name in PARAMETER_NAMES[:4]:
            estimate, want = fit[name], TRUE[j, PARAMETER_NAMES.index(name)]
            z = (estimate.value - want) / estimate.stderr
            assert abs(z) <= Z999, (fit.joint, name, estimate, want)
            low, high = estimate.interval
            if not low <= want <= high:
                outside.append(f'{fit.joint} {name} (z = {z:+.2f})')
            cells.append(f'{name} {estimate.value:.6g} +- {estimate.stderr:.2g}')
        print(f'  {fit.joint:<12}' + ', '.join(cells))
    print(f'  outside the 95 % intervals: {", ".join(outside) or "none"}')
    assert len(outside) <= 2


def test_the_95_percent_intervals_are_calibrated(excitation):
    """Over seeds, the true values fall inside about 95 % of the intervals: not luck."""
    z = []
    for seed in range(10):
        result = idf.fit_log(noisy_log(excitation, seed=100 + seed))
        z += [(fit[name].value - TRUE[j, PARAMETER_NAMES.index(name)]) / fit[name].stderr
              for j, fit in enumerate(result.joints) for name in PARAMETER_NAMES[:4]]
    z = np.array(z)
    coverage = np.mean(np.abs(z) <= idf.Z95)
    print(f'\ncoverage of the 95 % intervals over {len(z)} estimates: {100 * coverage:.1f} %, '
          f'mean z {z.mean():+.2f}, std z {z.std():.2f}')
    assert 0.9 <= coverage <= 0.995
    assert abs(z.mean()) < 0.3 and 0.6 < z.std() < 1.4


def test_coulomb_friction_is_fitted_when_asked(excitation):
    coulomb = (0.02, 0.05, 0.03, 0.01, 0.005)
    dynamics = dataclasses.replace(DYNAMICS, coulomb=coulomb)
    true = dynamics.as_array()
    noiseless = excitation_log(excitation, dynamics, rate=RATE, seconds=SECONDS)
    assert_recovered(idf.fit_log(noiseless, coulomb=True), NOISELESS_TOLERANCE, true,
                     PARAMETER_NAMES)
    result = idf.fit_log(noisy_log(excitation, seed=3, dynamics=dynamics), coulomb=True)
    assert_recovered(result, NOISY_TOLERANCE, true, PARAMETER_NAMES, zero_tolerance=1e-3)
    assert all('coulomb' in fit.to_dict() for fit in result.joints)
    # Without the Coulomb column the same data give a biased damping.
    assert abs(idf.fit_log(noiseless)['shoulder']['damping'].value - 0.08) > 0.01


def test_robust_fit_ignores_torque_spikes(excitation):
    log = noisy_log(excitation, seed=3)
    rng = np.random.default_rng(5)
    effort = log.effort.copy()
    rows = rng.choice(len(log), len(log) // 100, replace=False)
    effort[rows] += rng.choice((-0.5, 0.5), (len(rows), len(JOINTS)))
    spiky = dataclasses.replace(log, effort=effort)
    plain = np.abs(relative_errors(idf.fit_log(spiky))[:, :2]).max()
    robust_result = idf.fit_log(spiky, robust=True)
    robust = np.abs(relative_errors(robust_result)[:, :2]).max()
    print(f'\n1 % torque spikes of 0.5 N m: largest I/B error {plain:.1e} plain, '
          f'{robust:.1e} robust')
    assert plain > NOISY_TOLERANCE
    assert_recovered(robust_result, NOISY_TOLERANCE, zero_tolerance=1e-3)


def test_weights_of_zero_ignore_a_corrupted_stretch(excitation):
    log = excitation_log(excitation, DYNAMICS, rate=RATE, seconds=SECONDS)
    effort = log.effort.copy()
    bad = (log.times > 20.0) & (log.times < 25.0)
    effort[bad] += 0.3
    corrupted = dataclasses.replace(log, effort=effort)
    margin = filters.SG_WINDOW / 2
    weights = (~((log.times > 20.0 - margin) & (log.times < 25.0 + margin))).astype(float)
    assert_recovered(idf.fit_log(corrupted, weights=weights), NOISELESS_TOLERANCE)
    assert np.abs(relative_errors(idf.fit_log(corrupted))).max() > NOISELESS_TOLERANCE
    with pytest.raises(ValueError, match='weights'):
        idf.fit_log(corrupted, weights=weights[:-1])


def test_a_gap_is_not_differentiated_across(excitation):
    log = excitation_log(excitation, DYNAMICS, rate=RATE, seconds=SECONDS,
                         velocity=False)
    keep = (log.times < 30.0) | (log.times >= 30.5)          # 500 dropped messages
    gappy = log.rows(keep)
    result = idf.fit_log(gappy)
    assert_recovered(result, NOISELESS_TOLERANCE)
    assert result.settings['segments'] == 2
    assert any('1 gap(s)' in warning for warning in result.warnings)
    # Differentiating across it (no gap detection) ruins the fit.
    across = idf.fit_log(gappy, gap_factor=math.inf)
    assert np.abs(relative_errors(across)[:, :2]).max() > 0.01


def test_a_joint_that_never_moves_is_reported_unidentifiable(excitation):
    still = dataclasses.replace(excitation, a=excitation.a * [[1], [1], [1], [0], [1]],
                                b=excitation.b * [[1], [1], [1], [0], [1]])
    q_hold = still.offset[3]
    for noise in (0.0, 1.0):
        log = excitation_log(still, DYNAMICS, rate=RATE, seconds=SECONDS, velocity=False,
                             position_noise=noise * POSITION_NOISE,
                             effort_noise=noise * EFFORT_NOISE)
        fit = idf.fit_log(log)['wrist_pitch']
        for name in PARAMETER_NAMES[:4]:
            assert not fit[name].identifiable and math.isnan(fit[name].value), name
        text = ' '.join(fit.warnings)
        for name in ('inertia', 'damping', 'gravity_cos', 'gravity_sin'):
            assert name in text
        position, torque, stderr = fit.gravity_at
        assert position == pytest.approx(q_hold, abs=1e-4)
        assert torque == pytest.approx(DYNAMICS.gravity(np.full(5, q_hold))[3], abs=1e-4)
        as_json = fit.to_dict()
        assert as_json['inertia']['value'] is None and as_json['inertia']['identifiable'] is False
        # The joints that moved are unaffected.
        assert_recovered(idf.fit_log(log, joints=['shoulder']),
                         NOISY_TOLERANCE if noise else NOISELESS_TOLERANCE,
                         TRUE[1:2], zero_tolerance=1e-3)


def test_coulomb_is_unidentifiable_when_the_joint_moves_one_way():
    times = np.arange(20000) / RATE
    speed = 0.5 + 0.3 * np.sin(2 * np.pi * 0.3 * times)             # always forward [rad/s]
    q = np.column_stack([0.5 * times - 0.3 / (2 * np.pi * 0.3)
                         * (np.cos(2 * np.pi * 0.3 * times) - 1)] * 5)
    qd = np.column_stack([speed] * 5)
    qdd = np.column_stack([0.3 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * times)] * 5)
    log = JointLog(times, JOINTS, q, qd, DYNAMICS.torque(q, qd, qdd))
    fit = idf.fit_log(log, coulomb=True)['shoulder']
    assert not fit['coulomb'].identifiable
    assert any(w.startswith('coulomb: not identifiable') for w in fit.warnings)


def test_result_json_schema(excitation):
    result = idf.fit_log(noisy_log(excitation), coulomb=True)
    document = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert document['method'] == 'ls' and set(document['joints']) == set(JOINTS)
    joint = document['joints']['shoulder']
    for name in PARAMETER_NAMES:
        assert set(joint[name]) == {'value', 'stderr', 'ci95', 'identifiable'}
    for key in ('r2', 'rmse', 'samples', 'condition', 'gravity_at', 'warnings'):
        assert key in joint
    assert joint['samples'] == len(noisy_log(excitation))
    assert 1.0 < joint['condition'] < 1e3


# ---------------------------------------------------------------------------------------------
# doc/derivation.md's three experiments
# ---------------------------------------------------------------------------------------------

def test_experiments_reproduce_the_derivations_table():
    """
    Noiseless experiments on the mock's shoulder, T_I = 1.0 N m as in doc/derivation.md.

    G and B come out exact. I = T_I / qdd(0) is high by about B / I * window / 2, the damping
    that slows the joint inside the acceleration window: doc/derivation.md's 0.052051 (+0.098
    %) is that bias for a window of 1.27 ms (it does not state its rate or window), lying between
    what the method gives over 0.4 ms and over 4 ms at 10 kHz. Its B (0.079994) is 7.5e-5 below
    the true 0.08, which exact steady-state data do not reproduce (nor the method's bias, which
    is upward when the speed has not settled): a rounding of its simulation, within 1e-4.
    """
    rate = 10_000.0
    log = experiment_log(rate=rate, step_torque=np.full(5, SEED_STEP_TORQUE))
    shoulder = JOINTS.index('shoulder')
    inertia, damping = TRUE[shoulder, 0], TRUE[shoulder, 1]

    def fit(window):
        return idf.fit_experiments(log, ['shoulder'], initial_window=window)['shoulder']

    table = fit(idf.INITIAL_WINDOW)
    assert table.gravity_at[1] == pytest.approx(-SEED_TABLE['G'], abs=1e-12)
    assert table['gravity_cos'].value == pytest.approx(-SEED_TABLE['G'], abs=1e-12)
    assert table['damping'].value == pytest.approx(damping, rel=1e-9)
    assert table['damping'].value == pytest.approx(SEED_TABLE['B'], rel=1e-4)
    bias = damping / inertia * idf.INITIAL_WINDOW / 2
    assert table['inertia'].value == pytest.approx(inertia / (1 - bias), rel=2e-3)
    seed_window = 2 * (SEED_TABLE['I'] / inertia - 1) * inertia / damping
    assert seed_window == pytest.approx(1.27e-3, rel=0.01)
    assert fit(seed_window)['inertia'].value == pytest.approx(SEED_TABLE['I'], rel=1e-4)
    assert fit(4e-4)['inertia'].value < SEED_TABLE['I'] < fit(4e-3)['inertia'].value
    print(f'\nseed table: G {table.gravity_at[1]:.6g}, B {table["damping"].value:.6g}, I '
          f'{fit(seed_window)["inertia"].value:.6g} (window {1e3 * seed_window:.2f} ms), '
          f'I {table["inertia"].value:.6g} (window {1e3 * idf.INITIAL_WINDOW:.0f} ms)')


def test_experiments_beside_least_squares_on_the_same_noisy_log(excitation):
    """
    One noisy log, the experiments then (after a gap) the Fourier excitation: both methods.

    The experiment method's I is biased high by its initial-acceleration window (a finding,
    not a bug); least squares over the same log is within 2 %.
    """
    experiments = experiment_log(position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                                 velocity=False, seed=7)
    fourier = noisy_log(excitation, seed=8)
    log = JointLog(np.concatenate((experiments.times, experiments.times[-1] + 1.0
                                   + fourier.times)), JOINTS,
                   np.vstack((experiments.position, fourier.position)), None,
                   np.vstack((experiments.effort, fourier.effort)),
                   np.concatenate((experiments.phase, np.full(len(fourier), ''))))
    by_experiments = idf.fit_log(log, 'experiments')
    by_ls = idf.fit_log(log)
    assert by_ls.settings['segments'] == 2
    assert_recovered(by_ls, NOISY_TOLERANCE, zero_tolerance=1e-3)
    errors = {'experiments': relative_errors(by_experiments), 'ls': relative_errors(by_ls)}
    print('\nsame noisy log, relative error of I / B / G(hold pose) per joint:')
    for j, joint in enumerate(JOINTS):
        e, fit = errors['experiments'][j], by_experiments[joint]
        g_error = fit.gravity_at[1] - DYNAMICS.gravity(np.full(5, fit.gravity_at[0]))[j]
        print(f'  {joint:<12} experiments {e[0]:+.2%} / {e[1]:+.2%} / {g_error:+.1e} N m;   '
              f'LS {errors["ls"][j, 0]:+.2%} / {errors["ls"][j, 1]:+.2%}')
        assert abs(e[1]) < 0.01 and abs(g_error) < 1e-3           # B and G: fine
        predicted = TRUE[j, 1] / TRUE[j, 0] * idf.INITIAL_WINDOW / 2
        assert e[0] == pytest.approx(predicted, abs=0.5 * predicted)   # I: its own bias
        assert abs(e[0]) > abs(errors['ls'][j, 0])


def test_the_torque_steps_stderr_is_calibrated_at_100_hz():
    """
    Over seeds, I by the torque step scatters about its noiseless value as its stderr says.

    At 100 Hz the initial-acceleration window holds six samples, too few to measure their own
    noise: the stderr takes the noise of the hold (hundreds of samples). The noiseless log of
    the same design gives the method's deterministic bias, so z measures the noise alone. Where
    the quadratic misfits the decaying acceleration (B / I * window > 0.1: wrist roll) the
    residual is above the noise and the stderr errs large, never small.
    """
    rate, seeds = 100.0, 200
    reference = idf.fit_experiments(experiment_log(rate=rate))
    z = []
    for seed in range(seeds):
        result = idf.fit_experiments(experiment_log(
            rate=rate, position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE, seed=seed))
        z.append([(fit['inertia'].value - reference[fit.joint]['inertia'].value)
                  / fit['inertia'].stderr for fit in result.joints])
    z = np.array(z)
    print(f'\ntorque-step I at 100 Hz over {seeds} seeds: std of z per joint '
          + ' '.join(f'{v:.2f}' for v in z.std(axis=0))
          + f', beyond 3.29 stderr: {np.mean(np.abs(z) > Z999):.1%}')
    fits = TRUE[:, 1] / TRUE[:, 0] * idf.INITIAL_WINDOW <= 0.1
    assert np.all(z.std(axis=0) < 1.3) and np.all(z.std(axis=0)[fits] > 0.7)
    assert np.mean(np.abs(z) > Z999) < 0.01


def test_experiments_need_their_phases(excitation):
    log = noisy_log(excitation)
    with pytest.raises(LogError, match='phase labels'):
        idf.fit_log(log, 'experiments')
    labelled = experiment_log()
    no_step = dataclasses.replace(labelled, phase=np.where(labelled.phase == 'torque_step', '',
                                                           labelled.phase))
    with pytest.raises(LogError, match="'torque_step'"):
        idf.fit_log(no_step, 'experiments')
    with pytest.raises(ValueError, match='method ls only'):
        idf.fit_log(labelled, 'experiments', coulomb=True)
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        idf.fit_log(labelled, 'magic')


def test_torque_prediction_follows_the_measured_torque(excitation):
    log = noisy_log(excitation)
    for result in (idf.fit_log(log), idf.fit_log(experiment_log(), 'experiments')):
        times, measured, predicted = idf.torque_prediction(result, log)
        assert measured.shape == predicted.shape == (len(times), 5)
        rms = np.sqrt(np.mean((measured - predicted) ** 2, axis=0))
        assert np.all(rms < 0.2 * np.sqrt(np.mean(measured ** 2, axis=0)))


def test_too_few_samples_to_differentiate():
    times = np.arange(50) / RATE
    log = JointLog(times, JOINTS, np.zeros((50, 5)), None, np.zeros((50, 5)))
    with pytest.raises(LogError, match='too few samples'):
        idf.fit_log(log)


# ---------------------------------------------------------------------------------------------
# Logs on disk, the live window, the excitation
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_fit_of_a_recorded_bag(excitation, storage, tmp_path):
    log = excitation_log(excitation, DYNAMICS, rate=500.0, seconds=20.0, velocity=False)
    write_bag(log, tmp_path / 'run', storage=storage)
    assert_recovered(idf.fit_log(read_bag(tmp_path / 'run')), NOISELESS_TOLERANCE)


def test_sample_window_keeps_the_latest_samples_and_fits_them(excitation):
    log = excitation_log(excitation, DYNAMICS, rate=RATE, seconds=30.0)
    window = idf.SampleWindow(JOINTS, max_samples=20_000)
    for i in range(len(log)):
        assert window.append(log.times[i], log.position[i], log.effort[i], log.velocity[i])
    assert len(window) == 20_000
    kept = window.log()
    np.testing.assert_array_equal(kept.times, log.times[-20_000:])
    np.testing.assert_array_equal(kept.effort, log.effort[-20_000:])
    assert not window.append(log.times[-1], log.position[-1], log.effort[-1])     # not newer
    assert not window.append(log.times[-1] + 1, [math.nan] * 5, log.effort[-1])  # not finite
    assert window.refused == 2 and len(window) == 20_000
    assert_recovered(idf.fit_window(window), NOISELESS_TOLERANCE)
    assert window.append(log.times[-1] + 1, log.position[-1], log.effort[-1])     # no velocity
    assert window.log().velocity is None
    window.clear()
    assert len(window) == 0
    with pytest.raises(LogError, match='too few samples'):
        window.log()


def test_excitation_is_deterministic_at_rest_at_t0_and_within_limits(excitation):
    again = fourier_excitation(ARM, DYNAMICS, seed=1)
    np.testing.assert_array_equal(again.a, excitation.a)
    assert not np.array_equal(fourier_excitation(ARM, DYNAMICS, seed=2).a, excitation.a)
    t = np.linspace(0.0, excitation.period, 20001)
    q, qd, qdd = excitation.evaluate(t)
    np.testing.assert_allclose(q[0], (np.array(ARM.lower) + ARM.upper) / 2, atol=1e-12)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(q[-1], q[0], atol=1e-9)                     # periodic
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(q, dt, axis=0)[1:-1], qd[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(qd, dt, axis=0)[1:-1], qdd[1:-1], atol=1e-4)
    margin = EXCITATION_MARGIN * (1 + 1e-6)
    span = (np.array(ARM.upper) - ARM.lower) / 2
    centre = (np.array(ARM.upper) + ARM.lower) / 2
    assert np.all(np.abs(q - centre) <= margin * span)
    assert np.all(np.abs(qd) <= margin * np.array(ARM.velocity))
    assert np.all(np.abs(qdd) <= EXCITATION_ACCELERATION_LIMIT * (1 + 1e-6))
    assert np.all(np.abs(DYNAMICS.torque(q, qd, qdd)) <= margin * np.array(ARM.effort))
    assert np.all(np.abs(excitation.a).max(axis=1) > 0.1)                   # every joint moves


def test_excitation_refuses_an_impossible_start():
    with pytest.raises(ValueError, match='position range'):
        fourier_excitation(ARM, DYNAMICS, start=np.array(ARM.upper))
    weak = ARM.replace(effort=(10.0, 0.1, 6.0, 3.0, 1.0))                  # shoulder: 0.882
    with pytest.raises(ValueError, match='torque'):
        fourier_excitation(weak, DYNAMICS)


def test_dropped_samples_are_filled_exactly_enough():
    """Runs of up to MAX_FILLED_SAMPLES dropped samples come back within O(h^4) of the truth."""
    truth_log = excitation_log(fourier_excitation(seed=7), load_dynamics(),
                               seconds=5.0, rate=1000.0, velocity=False)
    drop = np.zeros(len(truth_log), dtype=bool)
    longest = filters.MAX_FILLED_SAMPLES
    drop[100:100 + longest] = True                     # the longest run that is filled
    drop[300:302] = True
    drop[1000:1000 + longest + 1] = True               # one longer: a gap, left as it is
    filled = filters.fill_dropped_samples(truth_log.rows(np.flatnonzero(~drop)))
    assert len(filled) == len(truth_log) - longest - 1
    assert 'dropped samples filled' in filled.notes[-1]
    kept = np.isin(truth_log.times, filled.times)
    np.testing.assert_allclose(filled.times, truth_log.times[kept], rtol=0, atol=1e-12)
    np.testing.assert_allclose(filled.position, truth_log.position[kept], rtol=0, atol=1e-9)
    np.testing.assert_allclose(filled.effort, truth_log.effort[kept], rtol=0, atol=1e-6)


EXPERIMENT_NUMBERS = ('hold_time', 'settle_time', 'speed_fraction', 'ramp_time', 'cruise_time',
                      'step_torque_fraction', 'step_time', 'return_time', 'excitation_seconds',
                      'lead_time')


@pytest.mark.parametrize('name', EXPERIMENT_NUMBERS)
@pytest.mark.parametrize('bad', [True, np.bool_(False), '0.5', None],
                         ids=['bool', 'numpy bool', 'string', 'None'])
def test_experiment_settings_refuse_a_bool_or_a_string_naming_the_field(name, bad):
    with pytest.raises(ValueError, match=f'^{name} must be a number, got '):
        ex.ExperimentSettings(**{name: bad})


def test_experiment_settings_refuse_bad_offsets_and_seeds():
    for offsets in ([0.0, True], ['0.5'], 0.5, (), [math.nan]):
        with pytest.raises(ValueError, match='^hold_offsets must be one or more finite angles'):
            ex.ExperimentSettings(hold_offsets=offsets)
    for seed in (True, 1.0, '3'):
        with pytest.raises(ValueError, match='^excitation_seed must be an integer'):
            ex.ExperimentSettings(excitation_seed=seed)


def test_experiment_settings_take_numpy_scalars_as_plain_floats():
    settings = ex.ExperimentSettings(
        hold_offsets=np.array([0.0, 0.25], dtype=np.float32), excitation_seed=np.int64(4),
        **{name: np.float32(0.5) for name in EXPERIMENT_NUMBERS})
    for name in EXPERIMENT_NUMBERS:
        value = getattr(settings, name)
        assert type(value) is float and value == 0.5, name
    assert settings.hold_offsets == (0.0, 0.25) and all(
        type(v) is float for v in settings.hold_offsets)
    assert type(settings.excitation_seed) is int and settings.excitation_seed == 4
    assert ex.ExperimentSettings(lead_time=2) == ex.ExperimentSettings(lead_time=2.0)
