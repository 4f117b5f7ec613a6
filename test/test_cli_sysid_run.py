"""arm-kinematics sysid run, the action's client, against a real sysid_node and mock over DDS."""

import json
import signal

from arm_kinematics.dynamics.simulation import ControlMode
from arm_kinematics.logs.joint_log import read_log
from arm_kinematics.ros.child import Child
import numpy as np
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, mock_arguments, start_mock

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

CLI = str(INSTALL_LIB / 'arm-kinematics')
PROG = 'arm-kinematics sysid run: '
RUN_DEADLINE_S = 20 * DEADLINE_S      # a whole run of the experiments
# The phases of a run of one joint without the excitation, as its feedback lines show them.
PHASES = ['-'] + ['hold', '-'] * 3 + ['velocity', '-'] * 2 + ['torque_step', '-'] * 2


def sysid_run(children, *args):
    """Start ``arm-kinematics sysid run`` (--timeout for sysid_node to be found) as a child."""
    child = Child([CLI, 'sysid', 'run', '--timeout', str(3 * DEADLINE_S), *map(str, args)])
    children.append(child)
    return child


def feedback_phases(stderr: str) -> list:
    """Return the phase of each feedback line, repeats in a row dropped."""
    phases = [line[len(PROG):].split()[0] for line in stderr.splitlines()
              if line.startswith(PROG) and line.endswith(' samples')]
    return [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]


def test_sysid_run_prints_its_feedback_and_both_tables(children, tmp_path):
    children += [Child.node('mock_hardware', *mock_arguments()),
                 Child.node('sysid_node', '-p', 'use_sim_time:=true')]
    bag = tmp_path / 'run'
    run = sysid_run(children, '--joints', 'shoulder', '--record', bag, '--json')
    assert run.wait(RUN_DEADLINE_S)
    err = run.stderr()
    assert run.returncode == 0, err
    answer = json.loads(run.stdout())
    assert answer['success'] and answer['status'] == 'succeeded'
    assert f'recorded to {bag}' in answer['message']
    experiments, least_squares = answer['experiments'], answer['least_squares']
    assert experiments['method'] == 'experiments' and least_squares['method'] == 'ls'
    assert list(experiments['joints']) == list(least_squares['joints']) == ['shoulder']
    shoulder = experiments['joints']['shoulder']
    assert shoulder['gravity_cos']['value'] == pytest.approx(-0.882, abs=1e-3)
    assert shoulder['damping']['stderr'] > 0 and shoulder['coulomb']['value'] is None
    assert feedback_phases(err) == PHASES
    assert '100.0%' in [line for line in err.splitlines() if line.endswith(' samples')][-1]
    assert {'hold', 'velocity', 'torque_step'} <= set(read_log(bag).phase)


def test_sysid_run_is_rejected_during_a_run_and_ctrl_c_cancels_it(ros, children):
    """
    The first run is cancelled by Ctrl-C in its velocity runs: the arm holds, and it prints.

    In real time, so that the rest of the first run (10 s and more) outlasts the second
    client's start and discovery even on a loaded machine: at 5x it sometimes ended first.
    """
    mock = start_mock(ros, real_time_factor=1.0)
    children.append(Child.node('sysid_node', '-p', 'use_sim_time:=true'))
    first = sysid_run(children)
    assert ros.spin_until(lambda: 'velocity' in first.stderr(), RUN_DEADLINE_S), first.stderr()
    second = sysid_run(children, '--json')
    assert ros.spin_until(lambda: not second.alive(), 3 * DEADLINE_S)
    first.process.send_signal(signal.SIGINT)
    assert ros.spin_until(lambda: not first.alive(), RUN_DEADLINE_S)
    assert second.returncode == 1 and 'goal rejected' in second.stderr(), second.stderr()
    assert second.stdout() == ''
    err = first.stderr()
    assert first.returncode == 130 and 'Traceback' not in err, err
    assert f'{PROG}cancelling the run: the arm holds' in err
    assert f'{PROG}cancelled: experiments stopped: cancelled; ' in err
    assert 'method: ls' in first.stdout()          # the table of what was recorded
    assert ros.spin_until(lambda: mock.sim.mode is ControlMode.POSITION)
    assert ros.spin_until(lambda: np.max(np.abs(mock.sim.qd)) < 1e-3)


def test_sysid_run_without_sysid_node_says_so(children):
    run = Child([CLI, 'sysid', 'run', '--timeout', '0.5'])
    children.append(run)
    assert run.wait(3 * DEADLINE_S)
    assert run.returncode == 1 and 'sysid/run_experiments: the action server is not available' \
        in run.stderr(), run.stderr()
    usage = Child([CLI, 'sysid', 'run', '--timeout', '0'])
    children.append(usage)
    assert usage.wait(3 * DEADLINE_S)
    assert usage.returncode == 2 and '--timeout must be > 0 s' in usage.stderr()
