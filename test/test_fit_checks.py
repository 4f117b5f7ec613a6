"""
The per-joint fit checks its data before numpy sees it, and says when an estimate is unphysical.

An arm at rest but for one short motion (a settling transient at start, one step) is what
sysid_node's window holds while idle: its fit must not let a raw numpy RuntimeWarning out (they
reached the node's output: per_joint.py "invalid value encountered in divide", "in sqrt"), and
an estimate outside physics must carry a warning naming the joint and the value.
"""

import warnings

from arm_kinematics.core.config import default_config
from arm_kinematics.identification import per_joint
from arm_kinematics.logs.joint_log import JointLog
import numpy as np
import pytest

NAMES = default_config().joint_names
RATE_HZ = 100.0
SECONDS = 30.0
REST = np.array([0.0, 0.1, 0.2, 0.3, 0.0])          # [rad]
HOLDING = np.array([0.0, 2.0, 1.0, 0.3, 0.0])       # [N m]
WRIST_PITCH = NAMES.index('wrist_pitch')


def still_log(motion: str) -> JointLog:
    """Return a log of the arm at rest for SECONDS but one short ``motion`` of wrist_pitch."""
    times = np.arange(int(SECONDS * RATE_HZ)) / RATE_HZ
    q = np.tile(REST, (len(times), 1))
    tau = np.tile(HOLDING, (len(times), 1))
    pitch = q[:, WRIST_PITCH]
    if motion == 'settling':          # a decaying wobble in the first second
        first = times < 1.0
        pitch[first] += 0.05 * np.exp(-5.0 * times[first]) * np.sin(20.0 * times[first])
    elif motion == 'bump':            # a 0.5 s bump half way
        bump = (times >= 15.0) & (times < 15.5)
        pitch[bump] += 0.02 * np.sin(np.linspace(0.0, np.pi, bump.sum()))
    elif motion == 'step':            # moved once, then still again
        pitch[times >= 20.0] += 0.05
    return JointLog(times, NAMES, q, np.gradient(q, times, axis=0), tau)


@pytest.mark.parametrize('motion', ['none', 'settling', 'bump', 'step'])
def test_an_idle_window_fits_without_a_numpy_warning(motion):
    with warnings.catch_warnings():
        warnings.simplefilter('error')          # any RuntimeWarning fails the test
        result = per_joint.fit_log(still_log(motion), 'ls')
    assert [fit.joint for fit in result.joints] == list(NAMES)


def test_solvable_refuses_a_zero_column_and_normal_equations_the_noise_leaves_indefinite():
    columns = np.column_stack([np.ones(50), np.linspace(-1.0, 1.0, 50)])
    weights = np.ones(50)
    assert per_joint._solvable(columns, weights, np.zeros(2))
    assert not per_joint._solvable(columns * [1.0, 0.0], weights, np.zeros(2))
    square = np.sum(columns ** 2, axis=0)
    assert not per_joint._solvable(columns, weights, np.array([0.0, 2.0]) * square / 50)


def test_a_negative_estimate_is_warned_about_naming_the_joint_and_the_value():
    result = per_joint.fit_log(still_log('step'), 'ls')
    fit = result['wrist_pitch']
    negative = {name: fit[name].value for name in per_joint.NON_NEGATIVE
                if name in fit.parameters and fit[name].value < 0.0}
    assert negative, 'the step log no longer gives a negative estimate: find another'
    for name, value in negative.items():
        expected = f'{name}: wrist_pitch {value:.3g} '
        assert any(w.startswith(expected) and 'outside physics' in w for w in fit.warnings)
        assert any(w.startswith(expected) for w in result.to_dict()['joints']['wrist_pitch'][
            'warnings'])
    others = [w for other in result.joints if other.joint != 'wrist_pitch'
              for w in other.warnings if 'outside physics' in w]
    assert not others


def test_the_node_message_carries_the_warning():
    from arm_kinematics.nodes.sysid_node import estimates_message

    result = per_joint.fit_log(still_log('step'), 'ls')
    message = estimates_message(result, SECONDS)
    pitch = next(j for j in message.joints if j.joint_name == 'wrist_pitch')
    assert any('outside physics' in w for w in pitch.warnings)


def test_the_live_rigid_body_fit_of_an_idle_arm_says_it_cannot_fit_yet():
    from arm_kinematics.identification import rigid_body
    from arm_kinematics.logs.joint_log import LogError

    log = still_log('settling')
    live = rigid_body.LiveRigidBodyFit(rigid_body.arm_model(default_config()))
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        live.add(log.times, log.position, log.effort, log.velocity)
        with pytest.raises(LogError, match='not enough excitation yet'):
            live.result()
