"""
arm-kinematics sysid record: real bags from the installed mock, Ctrl-C, errors; the example log.

The mock runs as its own process in simulated time; the recorder is the CLI (in-process, or as
the installed console script for Ctrl-C). Every bag is read back with the rosbags reader.
"""

import json
import pathlib
import signal
import time

from arm_kinematics.cli import main as cli
from arm_kinematics.cli.sysid_record import warn_if_late
from arm_kinematics.core.config import default_config
from arm_kinematics.core.names import absolute, TRAJECTORY_TOPIC
from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
from arm_kinematics.dynamics.rigid_body import load_true_inertials, RigidBodyArm
from arm_kinematics.identification.experiments import PhaseWindow, TrajectoryPlan
from arm_kinematics.identification.filters import sample_states
from arm_kinematics.identification.model_file import load_model
from arm_kinematics.logs.joint_log import read_log
from arm_kinematics.ros.child import Child
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, REPO
from rosbags.rosbag2 import Reader

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

EXAMPLE = REPO / 'msg_examples' / 'mock_log'
EXAMPLE_MAX_BYTES = 1_000_000
TRUTH = load_dynamics()          # the mock's per-joint plant: config/mock_hardware.yaml
# Least squares on the mock's 100 Hz joint states, noiseless: relative for I and B, [N m] for G.
LS_TOLERANCE = (0.01, 5e-4)
STEP_S = 0.01                    # the mock's joint states: 100 Hz


@pytest.fixture
def mock():
    # The per-joint plant: the per-joint fit below is exact on it (not on the coupled arm).
    node = Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p',
                      'real_time_factor:=10.0', '-p', 'dynamics.model:=per_joint')
    yield node
    node.stop()               # its own clean exit is test_mock_hardware's to check


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_fits_the_truth(capsys, path):
    code, out, err = run(capsys, 'sysid', 'fit', path, '--json')
    assert code == 0, err
    truth = TRUTH.as_array()
    for j, joint in enumerate(json.loads(out)['joints'].values()):
        for k, name in enumerate(PARAMETER_NAMES[:4]):
            value, want = joint[name]['value'], truth[j, k]
            if k < 2:
                assert abs(value / want - 1.0) < LS_TOLERANCE[0], (j, name, value, want)
            else:
                assert abs(value - want) < LS_TOLERANCE[1], (j, name, value, want)


def topics(path):
    with Reader(path) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def test_record_excites_the_rigid_arm_into_a_single_mcap_file_that_fits_its_truth(
        capsys, tmp_path):
    """
    The whole arm's excitation on the mock's rigid body (its default plant), then fitted.

    The rigid-body fit of the recording predicts the mock's true torque: RNEA of its truth
    (config/mock_hardware.yaml) plus friction, at the states of the recording.
    """
    mock = Child.node('mock_hardware', '-p', 'use_sim_time:=true', '-p',
                      'real_time_factor:=10.0')
    try:
        out = tmp_path / 'run.mcap'
        code, _, recorder_err = run(capsys, 'sysid', 'record', out, '--excite', '--timeout',
                                    DEADLINE_S)
    finally:
        mock.stop()
    # What the recorder and the mock said (either warns of an excitation that came late), for
    # every failure below: a string, which pytest shows whole (a tuple's repr it cuts short).
    err = f'\nsysid record said:\n{recorder_err}\nmock_hardware said:\n{mock.stderr()}'
    assert code == 0, err
    assert out.is_file() and list(tmp_path.iterdir()) == [out]      # no staging left
    log = read_log(out)
    assert np.mean(np.round(np.diff(log.times), 6) == STEP_S) > 0.99, err   # hardly any lost
    # Labelled by stream time (the stamps), however late the samples came: one run of
    # samples, stamped over the 20 s of the window (two 10 s periods) to within a sample. A
    # sample count would also count the states a loaded machine lost (best effort), so the
    # span is checked, allowing for states lost just outside the window's edges.
    excited = np.flatnonzero(log.phase == 'excitation')
    assert len(excited) > 1000 and np.all(np.diff(excited) == 1), err
    first, last = excited[0], excited[-1]
    assert 0 < first and last + 1 < len(log), err
    lost_at_edges = max(log.times[first] - log.times[first - 1],
                        log.times[last + 1] - log.times[last]) - STEP_S
    span = log.times[last] - log.times[first]
    assert 20.0 - 2 * STEP_S - lost_at_edges < span <= 20.0, f'{span} {lost_at_edges} {err}'
    assert topics(out)[absolute(TRAJECTORY_TOPIC)] == 1, err
    saved = tmp_path / 'model.yaml'
    code, _, fit_err = run(capsys, 'sysid', 'fit', out, '--model', 'rigid-body', '--save',
                           saved)
    assert code == 0, fit_err + err
    err += f'\nsysid fit said:\n{fit_err}'
    model = load_model(saved)
    predicted = model.predict(log)
    # The truth at the states the fit differentiated with (it chooses its window from the
    # data), and the torque the mock applied (noiseless: its effort is the plant's input).
    truth = RigidBodyArm(default_config(), load_true_inertials())
    q, qd, qdd = sample_states(log, window=model.settings['window'])
    rows = (np.all(np.isfinite(predicted), axis=1) & np.all(np.isfinite(qdd), axis=1)
            & np.all(np.abs(qd) > 1e-2, axis=1))
    assert rows.sum() > 1000, err
    true = np.array([truth.inverse_dynamics(*s) + truth.friction(s[1])
                     for s in zip(q[rows], qd[rows], qdd[rows])])
    for name, reference in (('the truth', true), ('the applied torque', log.effort[rows])):
        error = np.sqrt(np.mean((predicted[rows] - reference) ** 2, axis=0))
        rms = np.sqrt(np.mean(reference ** 2, axis=0))
        print(f'\nrecorded excitation, rigid-body fit against {name}: RMSE / RMS '
              + ', '.join(f'{e:.3%}' for e in error / rms))
        assert np.all((error / rms)[rms > 0.05] < 0.01), f'{name}: {error / rms} {err}'


def test_an_excitation_that_came_back_late_is_warned_of(capsys):
    """Came back before its first point: nothing; after: how late, and whether it was joined."""
    window = PhaseWindow('excitation', 11.0, 31.0)
    plan = TrajectoryPlan(10.0, np.array([0.0, 1.0, 21.0]), np.zeros((3, 5)), np.zeros((3, 5)),
                          (window,))
    said = []
    for seen_at in (9.9, 10.5, 11.2):
        warn_if_late(seen_at, plan)
        said.append(capsys.readouterr().err)
    assert said[0] == ''
    assert 'came back 0.5 s (stream time) after its first point' in said[1]
    assert 'before the excitation began' in said[1]
    assert 'came back 1.2 s' in said[2] and '0.2 s into the excitation itself' in said[2]
    assert 'joined it in progress' in said[2]


def test_record_stops_after_seconds_of_the_stream(capsys, tmp_path, mock):
    out = tmp_path / 'bag'
    code, _, err = run(capsys, 'sysid', 'record', out, '--seconds', 2, '--timeout', DEADLINE_S)
    assert code == 0, err
    assert (out / 'metadata.yaml').is_file()
    log = read_log(out)
    # It ends with the first state stamped 2 s or more after the first one (one more when a
    # best-effort sample at 2.000 s was lost).
    span = log.times - log.times[0]
    assert span[-1] >= 2.0 - 1e-6 and span[-2] < 2.0 - 1e-6, span[-3:]
    assert f'{len(log)} joint states over {span[-1]:.3f} s written to {out}' in err


def test_ctrl_c_ends_the_recording_and_still_writes_the_bag(tmp_path, mock, children):
    out = tmp_path / 'bag'
    recorder = Child([INSTALL_LIB / 'arm-kinematics', 'sysid', 'record', out,
                      '--timeout', DEADLINE_S])
    children.append(recorder)          # killed and closed at the end, pass or fail
    deadline = time.monotonic() + 3 * DEADLINE_S
    storage = out / 'bag.mcap'
    while time.monotonic() < deadline and not (
            storage.is_file() and storage.stat().st_size > 100_000):
        assert recorder.alive(), recorder.stderr()
        time.sleep(0.1)
    code = recorder.stop(signal.SIGINT, timeout=DEADLINE_S)    # SIGKILL (-9) if it hangs
    err = recorder.stderr()
    assert code == 0, err
    assert 'Traceback' not in err and 'written to' in err
    assert len(read_log(out)) > 100


def test_record_errors_exit_non_zero_with_a_message(capsys, tmp_path):
    taken = tmp_path / 'taken'
    taken.mkdir()
    code, _, err = run(capsys, 'sysid', 'record', taken)
    assert code == 2 and 'exists already' in err
    code, _, err = run(capsys, 'sysid', 'record', tmp_path / 'bag', '--seconds', -1)
    assert code == 2 and '--seconds must be > 0 s' in err
    code, _, err = run(capsys, 'sysid', 'record', tmp_path / 'nowhere' / 'bag')
    assert code == 2 and 'is not a directory' in err
    code, _, err = run(capsys, 'sysid', 'record', tmp_path / 'bag', '--topic', '/silent',
                       '--timeout', 0.5)            # nobody publishes /silent
    assert code == 1 and 'no joint state on /silent within 0.5 s' in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['taken']    # nothing written


def test_the_example_log_is_a_small_recording_of_the_mock_that_fits_its_truth(capsys):
    size = sum(p.stat().st_size for p in EXAMPLE.iterdir())
    assert size < EXAMPLE_MAX_BYTES
    assert pathlib.Path(EXAMPLE / 'metadata.yaml').read_text().startswith('# A rosbag2')
    log = read_log(EXAMPLE)
    assert set(np.round(np.diff(log.times), 6)) == {STEP_S}
    assert 'excitation' in set(log.phase)
    assert topics(EXAMPLE)[absolute(TRAJECTORY_TOPIC)] == 1
    assert_fits_the_truth(capsys, EXAMPLE)
