"""arm-kinematics sysid fit: real rosbag2 and CSV logs in, estimates out, bad logs refused."""

import json

from arm_kinematics.cli import main as cli
from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
from arm_kinematics.identification.excitation import excitation_log, fourier_excitation
from arm_kinematics.logs.joint_log import write_bag, write_csv
import pytest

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
    assert 'elbow' not in out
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
