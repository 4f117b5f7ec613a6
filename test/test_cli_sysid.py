"""arm-kinematics sysid fit: real rosbag2 and CSV logs in, estimates out, bad logs refused."""

import json

from arm_kinematics.cli import main as cli
from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.logs.joint_log import JointLog, write_bag, write_csv
import numpy as np
import pytest
from reference import excitation_log
from rigid_logs import exact_log, TRUE

TRUTH = load_dynamics()
# Relative tolerance on noiseless simulated data [1].
NOISELESS_TOL = 1e-3


@pytest.fixture(scope='module')
def log():
    """20 s of the mock's true response to a Fourier excitation at 1 kHz, noiseless."""
    return excitation_log(fourier_excitation(seed=3), TRUTH, seconds=20.0, rate=1000.0)


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3', 'csv'])
def test_fit_recovers_the_true_parameters(capsys, tmp_path, log, storage):
    path = tmp_path / ('log.csv' if storage == 'csv' else 'bag')
    if storage == 'csv':
        write_csv(log, path)
    else:
        write_bag(log, path, storage=storage)
    code, out, err = run(capsys, 'sysid', 'fit', path, '--json')
    assert code == 0, err
    answer = json.loads(out)
    truth = TRUTH.as_array()
    for j, name in enumerate(log.joint_names):
        joint = answer['joints'][name]
        for k, parameter in enumerate(PARAMETER_NAMES[:4]):
            if truth[j, k] != 0.0:
                assert joint[parameter]['value'] == pytest.approx(truth[j, k], rel=NOISELESS_TOL)
        assert joint['r2'] > 0.999 and joint['samples'] > 0


def test_text_output_and_plot(capsys, tmp_path, log):
    path = tmp_path / 'log.csv'
    write_csv(log, path)
    picture = tmp_path / 'fit.png'
    code, out, _ = run(capsys, 'sysid', 'fit', path, '--joints', 'shoulder', '--plot', picture)
    assert code == 0
    assert out.startswith('method: ls') and 'shoulder: r2' in out and 'inertia' in out
    assert 'elbow: r2' not in out and 'coupling: ' in out     # the others moved
    assert 'cross-validated error' in out
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_bad_logs_exit_2_naming_the_problem(capsys, tmp_path, log):
    code, _, err = run(capsys, 'sysid', 'fit', tmp_path / 'absent')
    assert code == 2 and 'no such file or directory' in err
    broken = tmp_path / 'broken.csv'
    broken.write_text('time,shoulder_position\n0.0,nan\n')
    code, _, err = run(capsys, 'sysid', 'fit', broken)
    assert code == 2 and 'broken.csv' in err
    bag = tmp_path / 'bag'
    write_bag(log, bag)
    code, _, err = run(capsys, 'sysid', 'fit', bag, '--topic', '/nothing_here')
    assert code == 2 and '/nothing_here' in err
    code, _, err = run(capsys, 'sysid', 'fit', bag, '--joints', 'no_such_joint')
    assert code == 2 and 'no_such_joint' in err


# ---------------------------------------------------------------------------------------------
# --model rigid-body, --save, predict, --validate, --consistent --urdf-out
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def rigid_logs():
    """Training and unseen logs of the rigid arm off its nominal inertials, lightly noisy."""
    training, unseen = (fourier_excitation(seed=s) for s in (1, 2))
    return (exact_log(training, seconds=30.0, effort_noise=1e-3, seed=1)[0],
            exact_log(unseen, seconds=20.0, effort_noise=1e-3, seed=2)[0])


def test_rigid_body_fit_save_predict_and_validate(capsys, tmp_path, rigid_logs):
    training, unseen = rigid_logs
    train, test = tmp_path / 'train.csv', tmp_path / 'test'
    write_csv(training, train)
    write_bag(unseen, test)
    saved = tmp_path / 'arm_model.yaml'
    code, out, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body', '--save', saved,
                         '--validate', test, '--json')
    assert code == 0, err
    answer = json.loads(out)
    # 42 base parameters of the arm and its drives, and a torque bias per joint (issue 18)
    assert answer['model'] == 'rigid-body' and len(answer['base_parameters']) == 47
    ratios = {j: e['ratio'] for j, e in answer['validation']['joints'].items()}
    assert ratios['shoulder'] < 0.01, ratios
    code, out, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body',
                         '--validate', test)
    assert code == 0 and 'base_0' in out and 'validation on' in out, err
    prediction = tmp_path / 'predicted.csv'
    code, out, err = run(capsys, 'sysid', 'predict', saved, test, '--csv', prediction, '--json')
    assert code == 0, err
    assert json.loads(out)['joints'] == answer['validation']['joints']
    rows = prediction.read_text().splitlines()
    assert rows[0] == 'time,' + ','.join(f'{j}_effort' for j in unseen.joint_names)
    assert len(rows) == len(unseen) + 1
    assert 'nan' not in prediction.read_text()      # one-sided windows at the ends


def test_consistent_fit_writes_a_urdf_pinocchio_loads(capsys, tmp_path, rigid_logs):
    import pinocchio as pin

    train = tmp_path / 'train.csv'
    write_csv(rigid_logs[0], train)
    urdf = tmp_path / 'identified.urdf'
    code, out, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body', '--consistent',
                         '--urdf-out', urdf)
    assert code == 0 and 'physically consistent' in out, err
    model = pin.buildModelFromUrdf(str(urdf))
    assert [model.inertias[i].mass > 0 for i in range(1, model.njoints)] == [True] * 5
    masses = [model.inertias[i].mass for i in range(1, model.njoints)]
    assert masses[1] == pytest.approx(TRUE.mass[1], rel=0.2)     # the shoulder link's


@pytest.mark.parametrize('options, message', [
    (['--method', 'experiments'], '--method applies to --model per-joint'),
    (['--joints', 'shoulder'], '--joints applies to --model per-joint'),
    (['--urdf-out', 'x.urdf'], '--urdf-out needs --consistent'),
])
def test_options_that_do_not_go_with_rigid_body_exit_2(capsys, tmp_path, rigid_logs, options,
                                                       message):
    train = tmp_path / 'train.csv'
    write_csv(rigid_logs[0], train)
    code, _, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body', *options)
    assert code == 2 and message in err


def test_a_urdf_whose_joints_are_not_the_logs_exits_2(capsys, tmp_path, rigid_logs):
    from arm_kinematics.core.config import default_config
    from arm_kinematics.core.urdf import arm_urdf
    import dataclasses

    arm = default_config()
    other = dataclasses.replace(arm, joint_names=('a', 'b', 'c', 'd', 'e'))
    urdf = tmp_path / 'other.urdf'
    urdf.write_text(arm_urdf(other))
    train = tmp_path / 'train.csv'
    write_csv(rigid_logs[0], train)
    code, _, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body', '--urdf', urdf)
    assert code == 2 and 'every joint' in err and 'a, b, c' in err


def test_predict_refuses_a_model_of_another_arm(capsys, tmp_path, rigid_logs):
    saved, train = tmp_path / 'm.yaml', tmp_path / 'train.csv'
    write_csv(rigid_logs[0], train)
    assert run(capsys, 'sysid', 'fit', train, '--joints', 'shoulder', '--save', saved)[0] == 0
    renamed = tmp_path / 'renamed.csv'
    log = rigid_logs[0]
    write_csv(JointLog(log.times, ('other',), log.position[:, 1:2], None, log.effort[:, 1:2]),
              renamed)
    code, _, err = run(capsys, 'sysid', 'predict', saved, renamed, '--csv', tmp_path / 'o.csv')
    assert code == 2 and 'shoulder' in err
    code, _, err = run(capsys, 'sysid', 'predict', train, train, '--csv', tmp_path / 'o.csv')
    assert code == 2 and 'train.csv' in err


def test_robust_and_plot_work_with_the_rigid_body_too(capsys, tmp_path, rigid_logs):
    """--robust (Huber weights) ignores torque spikes; --plot draws per-sample predictions."""
    log = rigid_logs[0]
    spiked = log.effort.copy()
    spiked[::97, 1] += 5.0                               # 1 % of the shoulder's samples
    train = tmp_path / 'spiked.csv'
    write_csv(JointLog(log.times, log.joint_names, log.position, None, spiked), train)
    clean = tmp_path / 'clean.csv'
    write_csv(log, clean)
    picture = tmp_path / 'rigid.png'
    answers = {}
    for name, path, options in (('clean', clean, []), ('plain', train, []),
                                ('robust', train, ['--robust', '--plot', picture])):
        code, out, err = run(capsys, 'sysid', 'fit', path, '--model', 'rigid-body', '--json',
                             *options)
        assert code == 0, err
        answers[name] = np.array([p['value'] for p in json.loads(out)['base_parameters']])
    off = {name: np.max(np.abs(answers[name] - answers['clean'])) for name in ('plain', 'robust')}
    assert off['robust'] < 0.2 * off['plain'], off
    assert picture.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
