"""
Physically consistent fits (``--consistent``) on a real arm and on a link-side-sensor arm.

Issue 18 item 8, through the CLI as a user runs it: every link's pseudo-inertia positive
semidefinite and its principal moments within the triangle inequality (both computed here from
the model file's standard parameters, not by the package), rotor inertias and frictions >= 0, a
held-out error at most CONSISTENT_COST times the unconstrained fit's on every joint; the
``--urdf-out`` file loads in Pinocchio, holds the same physical links, and its RNEA plus the model
file's drives and biases predicts what ``sysid predict`` does.
"""

import csv
import json
import pathlib

from arm_kinematics.cli.main import main
from arm_kinematics.dynamics.per_joint import load_dynamics
from arm_kinematics.identification import rigid_body as rb, transmission as tr
from arm_kinematics.identification.excitation import fourier_excitation, whole_arm_excitation
from arm_kinematics.logs.joint_log import read_csv, write_csv
import numpy as np
import pinocchio as pin
import pytest
from reference import principal_moments, pseudo_inertia, urdf_drive_prediction
from rigid_logs import ARM, EFFORT_NOISE, exact_log, POSITION_NOISE, TRUE
import scipy.signal
import yaml

DATA = pathlib.Path(__file__).resolve().parent / 'data'
CONSISTENT_COST = 1.1        # held-out error at most this times the unconstrained fit's
DRIVES = ('armature', 'damping', 'friction', 'own_damping', 'own_friction')
# The solver's tolerance: a bound or an eigenvalue this far below 0 (relative) is still 0.
SOLVER_SLACK = 1e-7
# A URDF's numbers are the model file's (repr): its prediction agrees to rounding.
URDF_AGREEMENT = 1e-7        # of the torque's RMS
LINK_SIDE = TRUE.replace(armature=(0.0,) * 5)   # a joint torque sensor sees no rotor


def fit_consistent(tmp_path, capsys, train, *options):
    """Run sysid fit --consistent --save --urdf-out; return (model file dict, URDF path)."""
    saved, urdf = tmp_path / 'consistent.yaml', tmp_path / 'consistent.urdf'
    code = main(['sysid', 'fit', str(train), '--model', 'rigid-body', *options, '--consistent',
                 '--save', str(saved), '--urdf-out', str(urdf), '--json'])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert json.loads(out)['consistent']
    return yaml.safe_load(saved.read_text()), saved, urdf


def predict(tmp_path, capsys, saved, log):
    """Run sysid predict; return its CSV read back as numbers (N, J)."""
    held, out = tmp_path / 'held.csv', tmp_path / 'predicted.csv'
    write_csv(log, held)
    assert main(['sysid', 'predict', str(saved), str(held), '--csv', str(out)]) == 0, \
        capsys.readouterr().err
    with open(out, newline='') as stream:
        rows = list(csv.reader(stream))
    return np.array([[float(v) for v in row[1:]] for row in rows[1:]])


def assert_physical(saved, urdf):
    """Every link a body that exists and every drive >= 0, in the file and in the URDF."""
    standard = saved['standard_parameters']
    links = [entry['link'] for entry in saved['kinematics']]
    written = pin.buildModelFromUrdf(str(urdf))
    for i, link in enumerate(links):
        theta = np.array([standard[f'{link}.{p}'] for p in rb.LINK_PARAMETERS])
        from_urdf = written.inertias[i + 1].toDynamicParameters()
        np.testing.assert_allclose(from_urdf, theta, rtol=1e-9, atol=1e-12 * abs(theta[0]))
        pseudo = np.linalg.eigvalsh(pseudo_inertia(theta))
        assert pseudo.min() >= -SOLVER_SLACK * pseudo.max(), (link, pseudo)
        moments = principal_moments(theta)
        assert moments.min() > 0, (link, moments)
        assert 2 * moments.max() <= moments.sum() * (1 + SOLVER_SLACK), (link, moments)
    drives = {n: v for n, v in standard.items() if n.rpartition('.')[2] in DRIVES}
    scale = max(abs(v) for v in drives.values())
    assert all(v >= -SOLVER_SLACK * scale for v in drives.values()), drives
    return drives


def assert_the_urdf_predicts_as_the_model_file(saved, urdf, log, predicted):
    """Assert the URDF's RNEA (Pinocchio) plus the file's drives and biases predict alike."""
    from_urdf = urdf_drive_prediction(urdf, saved, log)
    rms = np.sqrt(np.nanmean(predicted ** 2, axis=0))
    assert np.array_equal(np.isnan(from_urdf), np.isnan(predicted))
    assert np.nanmax(np.abs(from_urdf - predicted) / rms) < URDF_AGREEMENT


def assert_as_good_as_unconstrained(label, predicted, free, reference, rows):
    """
    Assert the consistent fit's held-out error within CONSISTENT_COST of the free one's.

    RMSE / RMS per joint against ``reference`` over ``rows`` ((N,), or (N, J) per joint) where
    the joint has a prediction; printed beside each other.
    """
    rows = np.broadcast_to(rows.reshape(len(rows), -1), predicted.shape) & np.isfinite(predicted)

    def errors(torque):
        return np.array([np.sqrt(np.mean((torque[r, j] - reference[r, j]) ** 2)
                                 / np.mean(reference[r, j] ** 2)) for j, r in enumerate(rows.T)])
    constrained, unconstrained = errors(predicted), errors(free)
    print(f'\n{label}, consistent (unconstrained) held-out RMSE / RMS: ' + ', '.join(
        f'{c:.2%} ({u:.2%})' for c, u in zip(constrained, unconstrained)))
    assert np.all(constrained <= CONSISTENT_COST * unconstrained)


def test_a_link_side_sensor_arm_fits_a_physical_arm_without_rotors(tmp_path, capsys):
    """--no-armature --consistent on a simulated arm whose torque sensors sit after the gears."""
    design = whole_arm_excitation(seed=0)
    log, *_ = exact_log(design, LINK_SIDE, seconds=32.0, position_noise=POSITION_NOISE,
                        effort_noise=EFFORT_NOISE, seed=61)
    unseen, truth, velocity = exact_log(fourier_excitation(ARM, load_dynamics(), seed=2),
                                        LINK_SIDE, seconds=20.0, seed=62,
                                        position_noise=POSITION_NOISE, effort_noise=EFFORT_NOISE)
    train = tmp_path / 'train.csv'
    write_csv(log, train)
    saved, path, urdf = fit_consistent(tmp_path, capsys, train, '--no-armature')
    assert not saved['drives']['armature']
    drives = assert_physical(saved, urdf)
    assert not [n for n in drives if n.endswith('.armature')]
    predicted = predict(tmp_path, capsys, path, unseen)
    free = rb.predict_log(rb.fit_rigid_body(log, armature=False), unseen)
    moving = np.abs(velocity) > rb.SIGN_VELOCITY     # slower: stiction, no model's
    assert_as_good_as_unconstrained('link-side arm', predicted, free, truth, moving)
    assert_the_urdf_predicts_as_the_model_file(saved, urdf, unseen, predicted)


@pytest.mark.slow
def test_the_consistent_tx40_predicts_as_well_and_its_urdf_as_its_model_file(
        tmp_path, capsys):
    """--consistent on real data (the TX40 cut, its coupled wrist): physical, as good, loadable."""
    log = read_csv(DATA / 'staubli_tx40.csv')
    urdf, drives = DATA / 'tx40_mdh_modified.urdf', DATA / 'staubli_tx40_transmission.yaml'
    fitted = log.rows(log.times < 5.5)
    train = tmp_path / 'train.csv'
    write_csv(fitted, train)
    saved, path, written = fit_consistent(tmp_path, capsys, train, '--urdf', str(urdf),
                                          '--transmission', str(drives))
    assert_physical(saved, written)
    held = (log.times >= 5.5) & (log.times < 7.5)
    unseen = log.rows(held)
    predicted = predict(tmp_path, capsys, path, unseen)
    model = rb.urdf_model(urdf)
    free = rb.predict_log(rb.fit_rigid_body(fitted, model, transmission=tr.load_yaml(drives)),
                          unseen, model)
    b, a = scipy.signal.butter(4, 25.0, fs=1.0 / np.median(np.diff(log.times)))
    reference = scipy.signal.filtfilt(b, a, log.effort, axis=0)[held]
    scored = (unseen.times >= 5.6) & (unseen.times <= 7.4)
    assert_as_good_as_unconstrained('TX40', predicted, free, reference, scored)
    assert_the_urdf_predicts_as_the_model_file(saved, written, unseen, predicted)
