"""
Identification of the whole arm as a rigid body: base parameters, recovery, prediction, honesty.

The logs are of an arm whose inertials differ from the nominal ones (a real arm is not its
CAD): exact Fourier motions with torques from Pinocchio's RNEA plus friction, or the mock's
simulation integrating them (ABA, 1 kHz, controllers), then seeded white noise. The figures the
tests print (pytest -s) are the ones quoted in the README.
"""

import dataclasses
import math
import os

from arm_kinematics.dynamics.per_joint import load_dynamics
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.identification.excitation import fourier_excitation, whole_arm_excitation
from arm_kinematics.identification.per_joint import fit_log
from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np
import pytest
from reference import inertials_from_parameters
from rigid_logs import (
    ARM, CARRYING, EFFORT_NOISE, exact_log, NAMES, NOMINAL, POSITION_NOISE, PREDICTION_GOAL,
    RATE, SECONDS, TRUE)


@pytest.fixture(scope='module')
def regressor():
    return rb.Regressor(rb.arm_model(ARM))


@pytest.fixture(scope='module')
def base(regressor):
    return rb.base_parameters(regressor)


@pytest.fixture(scope='module')
def motions():
    """
    Return training and unseen excitations, both designed on the nominal arm.

    Training: the whole arm's optimised excitation; unseen: a per-joint design.
    """
    return (whole_arm_excitation(seed=0), fourier_excitation(ARM, load_dynamics(), seed=2))


def with_biases(theta):
    """Return the standard parameters (13 J,) and zero torque biases, as the default fit."""
    return np.concatenate((theta, np.zeros(len(NAMES))))


def prediction_errors(predicted, truth, velocity):
    """
    RMSE / RMS per joint over the samples with a prediction, the joint faster than SIGN_VELOCITY.

    Slower, its Coulomb friction is anything within +-Fc (stiction), no model's to predict.
    """
    errors, rms = [], []
    for j in range(truth.shape[1]):
        rows = np.isfinite(predicted[:, j]) & (np.abs(velocity[:, j]) > rb.SIGN_VELOCITY)
        errors.append(np.sqrt(np.mean((predicted[rows, j] - truth[rows, j]) ** 2)))
        rms.append(np.sqrt(np.mean(truth[rows, j] ** 2)))
    return np.array(errors) / np.array(rms), np.array(rms)


def test_the_regressor_times_the_standard_parameters_is_rnea_plus_friction(regressor):
    """Y(q, qd, qdd) theta(inertials) equals Pinocchio's RNEA plus B qd + Fc sign qd."""
    arm = RigidBodyArm(ARM, TRUE)
    theta = rb.standard_parameters(TRUE)
    rng = np.random.default_rng(3)
    q, qd, qdd = (rng.uniform(-2, 2, (50, 5)) for _ in range(3))
    torque = regressor(q, qd, qdd) @ theta
    expected = [arm.inverse_dynamics(*s) + arm.friction(s[1]) for s in zip(q, qd, qdd)]
    assert np.max(np.abs(torque - expected)) < 1e-12
    assert len(theta) == len(regressor.names) == 65


def test_standard_parameters_round_trip_through_inertials():
    back = inertials_from_parameters(NAMES, rb.standard_parameters(TRUE))
    for field in ('mass', 'com', 'inertia', 'armature', 'damping', 'friction'):
        np.testing.assert_allclose(np.array(getattr(back, field)),
                                   np.array(getattr(TRUE, field)), rtol=1e-12, atol=1e-15)


def test_base_parameters_reproduce_every_torque_and_are_all_identifiable(regressor, base):
    """Y_base base(theta) == Y theta for any theta; Y_base has full column rank (by SVD)."""
    rng = np.random.default_rng(4)
    q = rng.uniform(ARM.lower, ARM.upper, (200, 5))
    qd, qdd = rng.uniform(-2, 2, (200, 5)), rng.uniform(-5, 5, (200, 5))
    y = regressor(q, qd, qdd)
    for _ in range(3):
        theta = rng.standard_normal(65)
        torque = y @ theta
        np.testing.assert_allclose(y[:, :, base.independent] @ base.project(theta), torque,
                                   atol=1e-9 * np.abs(torque).max())
    singular = np.linalg.svd(y.reshape(-1, 65), compute_uv=False)
    rank = int(np.sum(singular > 1e-9 * singular[0]))
    assert base.count == rank
    print(f'\n{base.count} base parameters of 65 standard ones; the first three: '
          + '; '.join(base.describe()[:3]))


def test_noiseless_logs_give_the_true_base_parameters(motions, base):
    training, unseen = motions
    log, *_ = exact_log(training, seconds=30.0)
    fit = rb.fit_rigid_body(log)
    true = fit.base.project(with_biases(rb.standard_parameters(TRUE)))
    # Not exact: the filtered equation of a nonlinear model holds to the window's smoothing
    # (about 1e-5 of the torque), and Coulomb friction is unknown where a joint rests.
    assert np.all(np.abs(fit.values - true) <= 1e-3 * np.abs(true) + 1e-6), fit.values - true
    test_log, truth, velocity = exact_log(unseen, seconds=30.0)
    errors, _ = prediction_errors(rb.predict_log(fit, test_log), truth, velocity)
    assert np.all(errors < 1e-4), errors


def test_an_unseen_motion_is_predicted_within_half_a_percent(motions):
    """
    The issue's goal, at its noise: 64 s of training at 200 Hz, a different excitation after.

    Beside it doc/derivation.md's per-joint model, fitted by least squares on the same log: it
    cannot hold the coupling, and says so only through its prediction error.
    """
    training, unseen = motions
    log, *_ = exact_log(training, position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                        seed=11)
    fit = rb.fit_rigid_body(log)
    test_log, truth, velocity = exact_log(unseen, position_noise=POSITION_NOISE,
                                          effort_noise=EFFORT_NOISE, seed=12)
    errors, rms = prediction_errors(rb.predict_log(fit, test_log), truth, velocity)
    per_joint = fit_log(log)
    print(f'\nunseen excitation, RMSE / RMS (torque RMS) at sigma_tau {EFFORT_NOISE} N m, '
          f'sigma_q {POSITION_NOISE} rad, {RATE:g} Hz, {SECONDS:g} s; condition '
          f'{fit.condition:.3g}:')
    for name, e, r in zip(NAMES, errors, rms):
        print(f'  {name:<12} rigid body {e:.3%}  ({r:.3f} N m RMS)')
    assert np.all(errors[rms >= CARRYING] <= PREDICTION_GOAL), errors
    assert per_joint.joints    # fitted; its error is test_the_per_joint_model_warns's


# A logged velocity as noisy as a real drive's (an encoder's difference): sign(qd_measured) flips
# wherever a joint reverses slower than this [rad/s]; and the training log's length [s].
VELOCITY_NOISE = 0.02
REVERSAL_SECONDS = 32.0


@pytest.mark.parametrize('coulomb_velocity', [0.0, 0.03], ids=['sharp', 'tanh'])
def test_coulomb_friction_follows_the_fits_velocity_not_a_noisy_logged_one(
        motions, coulomb_velocity):
    """
    Issue 18 item 6: friction predicted from the fit's own velocity meets the 0.5 % goal.

    The log carries a velocity with VELOCITY_NOISE: were Coulomb's sign taken from it, almost
    all the error would sit at reversals (4.5 / 1.5 / 1.3 % on the loaded joints). The fit and
    the prediction take qd from the position, so the logged velocity changes nothing; an arm
    whose friction reverses gradually (Fc tanh(qd / 0.03)) gets the tanh model it asks for,
    a sharp one keeps the sign.
    """
    training, unseen = motions
    noise = {'position_noise': POSITION_NOISE, 'effort_noise': EFFORT_NOISE, 'velocity': True,
             'velocity_noise': VELOCITY_NOISE, 'coulomb_velocity': coulomb_velocity}
    log, *_ = exact_log(training, seconds=REVERSAL_SECONDS, seed=41, **noise)
    fit = rb.fit_rigid_body(log)
    assert fit.settings['friction_velocity'] == coulomb_velocity
    test_log, truth, velocity = exact_log(unseen, seconds=20.0, seed=42, **noise)
    predicted = rb.predict_log(fit, test_log)
    np.testing.assert_array_equal(
        predicted, rb.predict_log(fit, dataclasses.replace(test_log, velocity=None)))
    errors, rms = prediction_errors(predicted, truth, velocity)
    print(f'\nnoisy logged velocity ({VELOCITY_NOISE} rad/s), Coulomb '
          f'{"tanh(v / %g)" % coulomb_velocity if coulomb_velocity else "sign"}: unseen '
          'RMSE / RMS ' + ', '.join(f'{n} {e:.3%}' for n, e in zip(NAMES, errors)))
    assert np.all(errors[rms >= CARRYING] <= PREDICTION_GOAL), errors


def test_a_log_without_every_joint_is_refused(motions):
    log, *_ = exact_log(motions[0], seconds=5.0)
    with pytest.raises(LogError, match='every joint'):
        rb.fit_rigid_body(log.select(NAMES[:4]))


def test_a_log_too_short_to_differentiate_is_refused(motions):
    log, *_ = exact_log(motions[0], seconds=0.1)
    with pytest.raises(LogError, match='too few samples'):
        rb.fit_rigid_body(log)


def test_json_names_every_base_parameter(motions):
    log, *_ = exact_log(motions[0], seconds=20.0)
    fit = rb.fit_rigid_body(log)
    out = fit.to_dict()
    assert out['model'] == 'rigid-body'
    assert len(out['base_parameters']) == fit.base.count
    assert all(math.isfinite(p['value']) for p in out['base_parameters'])


def test_the_consistent_fit_gives_a_physical_arm_that_predicts_as_well(motions):
    """
    The consistent fit: every link physical, and it predicts within 1.2x the unconstrained.

    Physical: positive mass, inertia positive definite and within the triangle inequality
    (ArmInertials checks them all).
    """
    training, unseen = motions
    log, *_ = exact_log(training, position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                        seed=21)
    free = rb.fit_rigid_body(log)
    fit = rb.fit_rigid_body(log, consistent=True)
    inertials = inertials_from_parameters(NAMES, fit.standard)    # raises if not physical
    assert all(m > 0 for m in inertials.mass)
    np.testing.assert_allclose(fit.values, fit.base.project(fit.standard), rtol=1e-12)
    test_log, truth, velocity = exact_log(unseen, position_noise=POSITION_NOISE,
                                          effort_noise=EFFORT_NOISE, seed=22)
    constrained, rms = prediction_errors(rb.predict_log(fit, test_log), truth, velocity)
    unconstrained, _ = prediction_errors(rb.predict_log(free, test_log), truth, velocity)
    print('\nconsistent fit, RMSE / RMS on the unseen excitation (unconstrained beside it): '
          + ', '.join(f'{n} {c:.3%} ({u:.3%})'
                      for n, c, u in zip(NAMES, constrained, unconstrained)))
    carrying = rms >= CARRYING
    assert np.all(constrained[carrying] <= 1.2 * unconstrained[carrying])


def test_the_urdf_gives_the_same_regressor(tmp_path, regressor):
    """The packaged URDF read by Pinocchio's parser: the same kinematics, the same Y."""
    from arm_kinematics.core.urdf import arm_urdf

    path = tmp_path / 'arm.urdf'
    path.write_text(arm_urdf(ARM))
    other = rb.Regressor(rb.urdf_model(path))
    assert other.joint_names == regressor.joint_names
    assert other.names == regressor.names
    rng = np.random.default_rng(5)
    q, qd, qdd = (rng.uniform(-2, 2, (20, 5)) for _ in range(3))
    np.testing.assert_allclose(other(q, qd, qdd), regressor(q, qd, qdd), atol=1e-12)


def test_a_bad_urdf_is_refused_by_name(tmp_path):
    path = tmp_path / 'bad.urdf'
    path.write_text('<robot name="x"><link name="a"/></robot>')
    with pytest.raises(ValueError, match='bad.urdf'):
        rb.urdf_model(path)
    with pytest.raises(ValueError, match='cannot read'):
        rb.urdf_model(tmp_path / 'missing.urdf')


def test_a_saved_model_predicts_as_the_fit_did(motions, tmp_path):
    """--save then predict: the same torques from the file alone, for both models."""
    from arm_kinematics.identification import model_file

    log, *_ = exact_log(motions[0], seconds=20.0)
    test_log, *_ = exact_log(motions[1], seconds=10.0)
    fit = rb.fit_rigid_body(log)
    rigid = model_file.from_fit(fit)
    np.testing.assert_array_equal(rigid.predict(test_log), rb.predict_log(fit, test_log))
    for identified in (rigid, model_file.from_fit(fit_log(log))):
        path = tmp_path / f'{identified.kind}.yaml'
        model_file.save_model(path, identified)
        loaded = model_file.load_model(path)
        predicted = identified.predict(test_log)
        if identified.kind == 'rigid-body':     # one-sided windows at the ends (issue 18)
            assert np.isfinite(predicted).all()
        else:
            assert np.isfinite(predicted[20:-20]).all() and np.isnan(predicted[:20]).all()
        np.testing.assert_allclose(loaded.predict(test_log), predicted, rtol=1e-12,
                                   atol=1e-12)


def test_a_model_file_that_is_not_one_is_refused(tmp_path):
    from arm_kinematics.identification import model_file

    path = tmp_path / 'm.yaml'
    for text, match in (('[1, 2]', 'not an identified model'),
                        ('format: arm_kinematics/identified_model\nversion: 9\n', 'version 9'),
                        ('format: arm_kinematics/identified_model\nversion: 1\nmodel: x\n',
                         'malformed')):
        path.write_text(text)
        with pytest.raises(model_file.ModelFileError, match=match):
            model_file.load_model(path)


def test_the_per_joint_model_warns_of_coupling_and_its_cv_error_shows_it(motions):
    """
    On the rigid arm the per-joint model's intervals look tight, yet it cannot predict.

    It says so: a coupling warning naming the joints that moved, and a cross-validated error
    far above the rigid-body model's on the same log; on its own plant (no coupling) the
    cross-validated error is at the noise.
    """
    from reference import excitation_log

    training, unseen = motions
    log, *_ = exact_log(training, position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                        seed=31)
    result = fit_log(log)
    assert any(w.startswith('coupling: base_yaw, shoulder') for w in result.warnings)
    cv = np.array([fit.cv_error for fit in result.joints])
    test_log, truth, velocity = exact_log(unseen, seed=32)
    from arm_kinematics.identification import model_file
    per_joint_errors, rms = prediction_errors(model_file.from_fit(result).predict(test_log),
                                              truth, velocity)
    plant = excitation_log(training, load_dynamics(), rate=RATE, seconds=SECONDS,
                           effort_noise=EFFORT_NOISE, seed=33)
    own = np.array([fit.cv_error for fit in fit_log(plant).joints])
    print('\nper-joint model on the rigid arm: cross-validated error '
          + ', '.join(f'{n} {c:.1%}' for n, c in zip(NAMES, cv))
          + '; unseen excitation ' + ', '.join(f'{e:.1%}' for e in per_joint_errors)
          + '; on its own plant ' + ', '.join(f'{c:.2%}' for c in own))
    carrying = rms >= CARRYING
    assert np.all(cv[carrying] > 0.02) and np.all(per_joint_errors[carrying] > 0.02)
    plant_rms = np.sqrt(np.mean(plant.effort ** 2, axis=0))
    assert np.all(own[plant_rms >= CARRYING] < 0.02) and np.all(own < cv)


def test_the_whole_arm_excitation_keeps_every_limit_and_starts_at_rest(tmp_path):
    """Checked on a fine grid by the rigid arm's own RNEA (the nominal arm's, as designed)."""
    design = whole_arm_excitation(seed=3, cache=str(tmp_path))
    again = whole_arm_excitation(seed=3, cache=str(tmp_path))           # from the cache
    for field in ('offset', 'a', 'b'):
        np.testing.assert_array_equal(getattr(again, field), getattr(design, field))
    assert len(list(tmp_path.glob('excitation-*.npz'))) == 1
    t = np.linspace(0.0, design.period, 20_000, endpoint=False)
    q, qd, qdd = design.evaluate(t)
    np.testing.assert_allclose(q[0], (np.array(ARM.lower) + np.array(ARM.upper)) / 2,
                               atol=1e-12)
    assert np.abs(qd[0]).max() < 1e-12 and np.abs(qdd[0]).max() < 1e-9
    margin = 0.8
    span = np.array(ARM.upper) - np.array(ARM.lower)
    assert np.all(q >= np.array(ARM.lower) + 0.1 * span - 1e-9)
    assert np.all(q <= np.array(ARM.upper) - 0.1 * span + 1e-9)
    assert np.all(np.abs(qd).max(0) <= margin * np.array(ARM.velocity))
    assert np.all(np.abs(qdd).max(0) <= 10.0 + 1e-9)
    arm = RigidBodyArm(ARM, NOMINAL)
    tau = np.array([arm.inverse_dynamics(*s) + arm.friction(s[1]) for s in zip(q, qd, qdd)])
    assert np.all(np.abs(tau).max(0) <= margin * np.array(ARM.effort) * (1 + 1e-3))


def test_each_criterion_improves_on_random_designs(regressor, base):
    """The design minimises its criterion: better than any of its random candidates alone."""
    def scores(design):
        t = np.linspace(0.0, design.period, 400, endpoint=False)
        y = regressor(*design.evaluate(t))[:, :, base.independent].reshape(-1, base.count)
        return (np.linalg.cond(y / np.linalg.norm(y, axis=0)), np.linalg.slogdet(y.T @ y)[1])

    conditioned = scores(whole_arm_excitation(seed=4, criterion='condition'))
    unrefined = scores(whole_arm_excitation(seed=4, criterion='condition', refinements=0,
                                            candidates=1))
    d_optimal = scores(whole_arm_excitation(seed=4))
    print(f'\nwhole-arm excitation: condition {conditioned[0]:.3g} (one random design '
          f'{unrefined[0]:.3g}); d-optimal log det {d_optimal[1]:.4g} (condition '
          f'{d_optimal[0]:.3g}), the best-conditioned {conditioned[1]:.4g}')
    assert conditioned[0] < unrefined[0]
    assert d_optimal[1] > conditioned[1]
    with pytest.raises(ValueError, match='criterion'):
        whole_arm_excitation(criterion='fastest')


# Noisy repetitions of the coverage test: make test's few (pooled over the 42 base parameters,
# 40 give 1680 z values: coverage to about 0.5 %, well inside the +-3 % asserted); make soak
# runs the 200 (ARM_KINEMATICS_COVERAGE_REPETITIONS=200).
COVERAGE_REPETITIONS = int(os.environ.get('ARM_KINEMATICS_COVERAGE_REPETITIONS', '40'))


@pytest.mark.slow
def test_the_95_percent_intervals_cover_the_truth_in_95_percent_of_repetitions():
    """
    Pooled over the base parameters, the 95 % intervals cover the truth 95 +- 3 % of the time.

    The issue's check: seeded noisy repetitions of one motion (COVERAGE_REPETITIONS; 200 in
    make soak), simulated once, the noise redrawn.
    """
    design = whole_arm_excitation(seed=0)
    clean, torque, _ = exact_log(design)
    true = None
    z = []
    for k in range(COVERAGE_REPETITIONS):
        rng = np.random.default_rng(1000 + k)
        log = JointLog(clean.times, clean.joint_names,
                       clean.position + POSITION_NOISE * rng.standard_normal(torque.shape),
                       None, torque + EFFORT_NOISE * rng.standard_normal(torque.shape))
        # the differentiator and the Coulomb model fixed (the defaults on this arm): the
        # intervals' coverage, 200 fits without the data-driven choices' cost
        fit = rb.fit_rigid_body(log, window=rb.SG_WINDOW, friction_velocity=0.0)
        if true is None:
            true = fit.base.project(with_biases(rb.standard_parameters(TRUE)))
        z.append((fit.values - true) / fit.stderr)
    z = np.array(z)
    coverage = float(np.mean(np.abs(z) <= rb.Z95))
    print(f'\n95 % intervals of {z.shape[1]} base parameters over {len(z)} repetitions: '
          f'coverage {coverage:.1%}, mean z {z.mean():+.3f}, std z {z.std():.3f}')
    assert 0.92 <= coverage <= 0.98


def test_the_live_fit_fed_in_batches_agrees_with_the_batch_fit(motions):
    """
    Normal equations summed batch by batch give the batch fit's values and stderrs.

    Values within 0.15 standard errors (at a batch's edges the sign of qd comes from
    the central difference), stderrs near the batch's sandwich; memory bounded (the pending
    samples never exceed a window and a batch).
    """
    log, *_ = exact_log(motions[0], position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                        seed=51, seconds=40.0)
    batch = rb.fit_rigid_body(log)
    live = rb.LiveRigidBodyFit()
    rng = np.random.default_rng(0)
    start = 0
    while start < len(log):
        stop = min(len(log), start + int(rng.integers(1, 400)))
        live.add(log.times[start:stop], log.position[start:stop], log.effort[start:stop])
        start = stop
        assert len(live._pending[0]) <= 2 * 20 + 1 + 400
    result = live.result()
    # 0.12 at most: the torque biases (issue 18) correlate with the Coulomb terms, whose sign
    # at a batch's edges comes from the central difference (0.075 without the biases)
    assert np.all(np.abs(result.values - batch.values) <= 0.15 * batch.stderr)
    ratio = result.stderr / batch.stderr
    print(f"\nlive fit: stderr / the batch sandwich's: {ratio.min():.2f} .. {ratio.max():.2f}")
    assert np.all((0.7 < ratio) & (ratio < 1.4))
    assert result.samples == len(log)


def test_the_live_fit_starts_a_new_segment_at_a_dropped_sample(motions):
    """Samples dropped inside batches (as over a loaded DDS): each gap restarts the segment."""
    log, *_ = exact_log(motions[0], position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE,
                        seed=52, seconds=40.0)
    batch = rb.fit_rigid_body(log)
    keep = np.ones(len(log), dtype=bool)
    keep[np.random.default_rng(1).choice(len(log), 40, replace=False)] = False   # 0.5 %
    live = rb.LiveRigidBodyFit()
    rows = np.flatnonzero(keep)
    for piece in np.array_split(rows, 37):
        live.add(log.times[piece], log.position[piece], log.effort[piece])
    result = live.result()
    assert np.all(np.abs(result.values - batch.values) <= 3.0 * batch.stderr)


def test_a_negative_drive_term_is_named_as_outside_physics(motions):
    log, *_ = exact_log(motions[0], seconds=20.0)
    fit = rb.fit_rigid_body(log)
    assert not [w for w in fit.warnings if 'outside physics' in w]
    terms = [entry for entry in rb.drive_report(fit)
             if entry['alone'] and entry['name'].endswith('.damping')]
    assert terms, 'no damping identified alone'
    name = terms[0]['name']
    values = fit.values.copy()
    values[[fit.base.names[c] for c in fit.base.independent].index(name)] = -0.25
    found = rb.implausible_drives(dataclasses.replace(fit, values=values))
    owner, _, kind = name.rpartition('.')
    assert list(found) == [(owner, kind)]
    assert f'{owner} damping -0.25 N m s/rad is negative' in found[owner, kind]
