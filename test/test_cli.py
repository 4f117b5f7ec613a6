"""The arm-kinematics command line: output, JSON, and bad input answered with exit codes."""

import json
import math

from arm_kinematics.cli import main as cli
from arm_kinematics.core.config import default_config, default_config_path
from arm_kinematics.core.kinematics import fk_position
import numpy as np
import pytest

ARM = default_config()


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_fk_json_is_the_core_fk(capsys):
    q = [0.1, -0.4, 0.9, 0.2, 0.3]
    code, out, _ = run(capsys, 'fk', *q, '--json')
    assert code == 0
    answer = json.loads(out)
    assert answer['frame_id'] == 'base_link'
    np.testing.assert_allclose([answer['position'][k] for k in 'xyz'], fk_position(q, ARM),
                               atol=1e-15)
    assert answer['joint_names'] == list(ARM.joint_names)


def test_fk_text_and_bad_values(capsys):
    code, out, _ = run(capsys, 'fk', 0, 0, 0, 0, 0)
    assert code == 0 and '0.480000000000' in out
    code, _, err = run(capsys, 'fk', 0, 'nan', 0, 0, 0)
    assert code == 2 and 'joint angles must be finite' in err
    with pytest.raises(SystemExit) as exit_info:
        cli.main(['fk', '0', '0'])
    assert exit_info.value.code == 2


def test_ik_round_trip_through_json(capsys):
    code, out, _ = run(capsys, 'ik', 0.25, -0.05, 0.04, '--pitch', 1.2, '--roll', 0.3,
                       '--all', '--json')
    answer = json.loads(out)
    assert code == 0 and answer['success'] and answer['status'] == 'OK'
    assert len(answer['solutions']) >= 2
    for solution in answer['solutions']:
        np.testing.assert_allclose(fk_position(solution['positions'], ARM), [0.25, -0.05, 0.04],
                                   atol=1e-9)
        q = solution['positions']
        assert math.isclose(q[4], 0.3)


def test_ik_failures_exit_one_with_the_reason(capsys):
    code, _, err = run(capsys, 'ik', 2.0, 0.0, 0.0)
    assert code == 1 and 'OUT_OF_REACH' in err
    code, out, _ = run(capsys, 'ik', 0.0, 0.0, 0.1, '--json')
    answer = json.loads(out)
    assert code == 1 and answer['error_code'] == 3 and 'cylinder' in answer['message']
    code, _, err = run(capsys, 'ik', 0.2, 0.0, 'inf')
    assert code == 1 and 'NOT_FINITE' in err
    code, _, err = run(capsys, 'ik', 0.2, 0.0, 0.1, '--seed', 0, 0, 'nan', 0, 0)
    assert code == 2 and '--seed must be 5 finite' in err


def test_ik_text_lists_the_best_branch(capsys):
    code, out, _ = run(capsys, 'ik', 0.25, 0.05, 0.05)
    assert code == 0 and out.startswith('FRONT_UP:') and out.count('rad') == 5


def test_urdf_and_a_bad_config(capsys, tmp_path):
    code, out, _ = run(capsys, 'urdf')
    assert code == 0 and '<robot name="arm_kinematics">' in out
    target = tmp_path / 'arm.urdf'
    assert run(capsys, 'urdf', '-o', target)[0] == 0 and target.read_text() == out
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    joint_names: [a]\n')
    code, _, err = run(capsys, '--config', bad, 'fk', 0, 0, 0, 0, 0)
    assert code == 2 and 'missing parameter' in err


@pytest.mark.parametrize('before', [True, False], ids=['before', 'after the command'])
def test_config_goes_before_or_after_the_command(capsys, tmp_path, before):
    """Every command takes --config FILE, before its name or after it."""
    longer = tmp_path / 'arm.yaml'
    longer.write_text(default_config_path().read_text().replace('l1: 0.20', 'l1: 0.30'))
    config = ['--config', longer]
    command = ['fk', *[0.0] * 5, '--json']
    argv = [*config, *command] if before else [*command, *config]
    code, out, _ = run(capsys, *argv)
    assert code == 0 and json.loads(out)['position']['x'] == pytest.approx(0.58)
    code, _, err = run(capsys, 'sysid', 'fit', 'nothing.csv', '--config', tmp_path / 'absent')
    assert code == 2 and 'cannot read parameter file' in err
    code, out, _ = run(capsys, 'urdf', '--config', longer)
    assert code == 0 and '<origin xyz="0.3 0.0 0.0"' in out


def test_sysid_takes_config_after_its_name_too(capsys, tmp_path):
    """``sysid --config FILE ACTION`` works like every other command; the later --config wins."""
    good, absent = default_config_path(), tmp_path / 'absent'
    code, _, err = run(capsys, 'sysid', '--config', absent, 'fit', 'nothing.csv')
    assert code == 2 and 'cannot read parameter file' in err
    for argv in (['sysid', '--config', absent, 'fit', 'nothing.csv', '--config', good],
                 ['--config', absent, 'sysid', '--config', good, 'fit', 'nothing.csv']):
        code, _, err = run(capsys, *argv)
        assert code == 2 and 'cannot read parameter file' not in err and 'nothing.csv' in err
    for argv in (['sysid', '--config', good, 'fit', 'nothing.csv', '--config', absent],
                 ['--config', good, 'sysid', '--config', absent, 'fit', 'nothing.csv']):
        code, _, err = run(capsys, *argv)
        assert code == 2 and 'cannot read parameter file' in err
    with pytest.raises(SystemExit) as exit_info:
        cli.main(['sysid', '--help'])
    assert exit_info.value.code == 0 and '--config YAML' in capsys.readouterr().out


def test_the_urdf_carries_the_inertials(capsys):
    code, out, _ = run(capsys, 'urdf')
    assert code == 0 and out.count('<inertial>') == 5 and out.count('<dynamics ') == 5
