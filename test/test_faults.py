"""The mock arm misbehaving: frozen, dropping and delaying; fk_node and identification cope."""

import math

from arm_kinematics.dynamics.per_joint import load_dynamics, PARAMETER_NAMES
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.identification.per_joint import fit_log, fit_window, SampleWindow
from arm_kinematics.nodes.fk_node import FKNode
from arm_kinematics.nodes.mock_hardware import MockHardware
from arm_kinematics.ros.common import JOINT_STATE_QOS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from reference import excitation_log

from sensor_msgs.msg import JointState

# Real nodes over DDS (make test-fast skips them).
pytestmark = pytest.mark.ros

TRUTH = load_dynamics()
FAST_DIAGNOSTICS = {'stale_timeout': 0.3, 'diagnostics_period': 0.1}


def overrides(values):
    return [Parameter(name, value=value) for name, value in values.items()]


def stamp_ns(message):
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


def test_a_frozen_mock_is_diagnosed_and_poses_resume_by_themselves(ros):
    mock = ros.add_node(MockHardware)
    fk = ros.add_node(FKNode, parameter_overrides=overrides(FAST_DIAGNOSTICS))
    poses = ros.collect(PoseStamped, 'ee_pose')
    reports = ros.collect(DiagnosticArray, '/diagnostics')

    def level():
        return reports[-1].status[0].level if reports else None

    assert ros.spin_until(lambda: len(poses) > 20 and level() == DiagnosticStatus.OK)
    mock.set_parameters([Parameter('fault_freeze_duration', value=2.0)])
    assert ros.spin_until(lambda: level() == DiagnosticStatus.WARN, timeout=1.5)
    assert 'joint_states stale' in reports[-1].status[0].message
    frozen = len(poses)
    assert ros.spin_until(lambda: level() == DiagnosticStatus.OK, timeout=5.0)
    assert ros.spin_until(lambda: len(poses) > frozen + 20)
    # No pose for input that is not there: each pose carries its joint state's stamp, so none
    # repeated through the freeze (stamps strictly increasing). (Not the freeze's length in
    # stamps: it is 2 s of wall time, and a loaded mock steps less sim time in it.)
    stamps = np.array([stamp_ns(pose) for pose in poses])
    assert np.all(np.diff(stamps) > 0)
    assert fk.input_monitor.refused_count == 0


def test_dropped_and_late_joint_states_each_still_get_their_pose(ros):
    faults = {'fault_drop_fraction': 0.2, 'fault_latency': 0.02, 'seed': 3}
    ros.add_node(MockHardware, parameter_overrides=overrides(faults))
    ros.add_node(FKNode)
    states = ros.collect(JointState, 'joint_states', JOINT_STATE_QOS)
    poses = ros.collect(PoseStamped, 'ee_pose')
    assert ros.spin_until(lambda: len(states) > 300, timeout=20.0)
    sent = {stamp_ns(s) for s in states}

    def unanswered():
        return sent - {stamp_ns(p) for p in poses}

    # Wait for the poses still in flight; at most 1 % of the received states may lack one.
    assert ros.spin_until(lambda: len(unanswered()) <= 0.01 * len(sent)), (
        f'{len(unanswered())} of {len(sent)} received states got no pose')
    stamps = np.sort(np.array(list(sent))) / 1e9
    steps = np.round(np.diff(stamps) / 0.01)          # in sample periods (100 Hz)
    dropped = np.sum(steps - 1) / np.sum(steps)
    assert 0.1 < dropped < 0.3, f'dropped share {dropped:.2f}, asked 0.2'


def test_identification_across_dropped_samples_stays_within_the_noise_figures():
    """20 % of the samples dropped at random: gaps are not differentiated across."""
    log = excitation_log(fourier_excitation(seed=5), TRUTH, seconds=60.0, rate=1000.0,
                         position_noise=1e-4, effort_noise=1e-3, velocity=False, seed=5)
    keep = np.random.default_rng(5).random(len(log)) > 0.2
    result = fit_log(log.rows(np.flatnonzero(keep)))
    truth = TRUTH.as_array()
    for j, fit in enumerate(result.joints):
        for k, name in enumerate(PARAMETER_NAMES[:2]):      # I and B: the hard ones
            assert fit[name].value == pytest.approx(truth[j, k], rel=0.02), (fit.joint, name)


def test_a_window_of_a_million_samples_stays_bounded_and_fits():
    names = ('base_yaw', 'shoulder', 'elbow', 'wrist_pitch', 'wrist_roll')
    window = SampleWindow(names, max_samples=10**6)
    footprint = sum(a.nbytes for a in vars(window).values() if isinstance(a, np.ndarray))
    log = excitation_log(fourier_excitation(seed=6), TRUTH, seconds=1100.0, rate=1000.0,
                         velocity=False)
    for t, q, tau in zip(log.times, log.position, log.effort):
        window.append(t, q, tau)
    assert len(window) == 10**6
    assert sum(a.nbytes for a in vars(window).values() if isinstance(a, np.ndarray)) == footprint
    result = fit_window(window)
    assert result['shoulder']['inertia'].value == pytest.approx(TRUTH.inertia[1], rel=1e-3)
    assert math.isfinite(result['wrist_roll']['damping'].value)
