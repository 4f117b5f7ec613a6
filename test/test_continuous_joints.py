"""
Continuous joints (URDF ``continuous``: Pinocchio's (cos, sin), nq != nv) in the rigid-body fit.

A turntable that turns past +-pi, a pitch joint and a continuous spin about an oblique axis;
the log holds one angle per joint, wrapped to (-pi, pi] as a continuous joint's driver may
report it. The reference is Pinocchio's own continuous joint: the torques come from its RNEA
on (cos, sin) configurations of an arm whose inertials are off the URDF's.
"""

import json
import math

from arm_kinematics.cli import main as cli
from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.logs.joint_log import JointLog, write_csv
import numpy as np
import pinocchio as pin
import pytest

URDF = """<?xml version="1.0"?>
<robot name="turntable">
  <link name="base_link"/>
  <link name="table">
    <inertial><origin xyz="0.01 0.02 0.05"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0.15 0 0.01"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial>
  </link>
  <link name="wheel">
    <inertial><origin xyz="0.02 0.01 0.03"/><mass value="0.3"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0006"/></inertial>
  </link>
  <joint name="yaw" type="continuous">
    <parent link="base_link"/><child link="table"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="5"/>
  </joint>
  <joint name="pitch" type="revolute">
    <parent link="table"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="3"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="arm"/><child link="wheel"/>
    <origin xyz="0.3 0 0" rpy="0 0.3 0"/><axis xyz="0.6 0 0.8"/>
  </joint>
</robot>
"""
NAMES = ('yaw', 'pitch', 'spin')
CONTINUOUS = np.array([True, False, True])
DAMPING, FRICTION = np.array([0.05, 0.03, 0.01]), np.array([0.02, 0.04, 0.01])
RATE = 200.0          # [Hz]
TORQUE_NOISE = 1e-3   # [N m] on the CLI's logs


@pytest.fixture(scope='module')
def urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp('continuous') / 'turntable.urdf'
    path.write_text(URDF)
    return path


def true_model(urdf):
    """Return the URDF's Pinocchio model (continuous joints as (cos, sin)), inertials off."""
    model = pin.buildModelFromUrdf(str(urdf))
    for i in range(1, model.njoints):
        nominal = model.inertias[i]
        model.inertias[i] = pin.Inertia(1.2 * nominal.mass, nominal.lever + 0.01,
                                        1.3 * nominal.inertia)
    model.gravity = pin.Motion(np.array((0.0, 0.0, -9.81)), np.zeros(3))
    return model


def configuration(model, angles):
    """Return Pinocchio's q (nq,) of one angle per joint: (cos, sin) for a continuous one."""
    return np.concatenate([[math.cos(a), math.sin(a)] if model.joints[i + 1].nq == 2 else [a]
                           for i, a in enumerate(angles)])


def motion(seconds, phase):
    """Return t, angles, velocities, accelerations (N, 3): yaw and spin turn past +-pi."""
    t = np.arange(int(round(seconds * RATE))) / RATE
    amplitude = np.array([[4.0, 0.9, 5.0], [0.6, 0.4, 1.0]])
    omega = np.array([[0.5, 0.9, 0.7], [2.3, 2.1, 2.9]])
    shift = np.array([[0.0, 0.3, 1.0], [1.0, 2.0, 0.5]]) + phase
    q = qd = qdd = 0.0
    for a, w, s in zip(amplitude, omega, shift):
        q = q + a * np.sin(w * t[:, None] + s)
        qd = qd + a * w * np.cos(w * t[:, None] + s)
        qdd = qdd - a * w * w * np.sin(w * t[:, None] + s)
    return t, q, qd, qdd


def simulated_log(urdf, seconds, phase, noise=0.0):
    """
    Return the true arm's log (angles wrapped) and its torque: Pinocchio's RNEA on (cos, sin).

    ``noise`` [N m]: seeded white noise on the logged torque.
    """
    model = true_model(urdf)
    data = model.createData()
    t, q, qd, qdd = motion(seconds, phase)
    tau = np.array([pin.rnea(model, data, configuration(model, a), v, w)
                    for a, v, w in zip(q, qd, qdd)])
    tau += DAMPING * qd + FRICTION * np.sign(qd)
    wrapped = q.copy()
    wrapped[:, CONTINUOUS] = np.angle(np.exp(1j * q[:, CONTINUOUS]))
    noisy = tau + noise * np.random.default_rng(int(10 * phase)).standard_normal(tau.shape)
    return JointLog(t, NAMES, wrapped, None, noisy), tau


def test_a_continuous_joint_is_the_revolute_joint_about_its_axis(urdf):
    """The model the fit uses: Pinocchio's own (cos, sin) RNEA and frames at every state."""
    original = true_model(urdf)
    model = rb.revolute_model(original)
    assert original.nq == 5 and model.nq == model.nv == 3
    assert list(rb.continuous_joints(model)) == list(CONTINUOUS)
    assert rb.link_names(model) == ('table', 'arm', 'wheel')
    theta = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, 4)])
    regressor = rb.Regressor(original)     # takes the (cos, sin) model as it comes
    assert regressor.model.nq == 3
    rng = np.random.default_rng(0)
    data, ours = original.createData(), model.createData()
    for _ in range(20):
        a, v, w = rng.uniform(-5, 5, 3), rng.normal(size=3), rng.normal(size=3)
        expected = pin.rnea(original, data, configuration(original, a), v, w)
        np.testing.assert_allclose(regressor(a, v, w)[0, :, :30] @ theta, expected, atol=1e-12)
        pin.framesForwardKinematics(original, data, configuration(original, a))
        pin.framesForwardKinematics(model, ours, a)
        for k in range(len(original.frames)):
            np.testing.assert_allclose(ours.oMf[k].homogeneous, data.oMf[k].homogeneous,
                                       atol=1e-12)


def test_continuous_joints_are_fitted_like_revolute_ones_from_wrapped_angles(urdf):
    """Noiseless: the true base parameters, and an unseen motion predicted to 1e-4."""
    log, _ = simulated_log(urdf, 30.0, 0.0)
    assert np.abs(np.diff(log.position[:, 0])).max() > 6.0       # it wraps
    model = rb.urdf_model(urdf)
    fit = rb.fit_rigid_body(log, model)
    truth = true_model(urdf)
    theta = np.concatenate([truth.inertias[i].toDynamicParameters() for i in range(1, 4)]
                           + [np.zeros(3), DAMPING, FRICTION, np.zeros(3)])
    true = fit.base.project(theta)
    assert np.all(np.abs(fit.values - true) <= 1e-3 * np.abs(true) + 1e-6), fit.values - true
    unseen, tau = simulated_log(urdf, 10.0, 1.3)
    predicted = rb.predict_log(fit, unseen, model)
    error = np.sqrt(np.mean((predicted - tau) ** 2, axis=0) / np.mean(tau ** 2, axis=0))
    assert np.all(error < 1e-4), error


def test_sysid_fits_and_predicts_a_urdf_with_continuous_joints(urdf, tmp_path, capsys):
    """The CLI end to end: fit --urdf --save, predict, --consistent --urdf-out Pinocchio loads."""
    train, test = tmp_path / 'train.csv', tmp_path / 'test.csv'
    write_csv(simulated_log(urdf, 20.0, 0.0, TORQUE_NOISE)[0], train)
    write_csv(simulated_log(urdf, 10.0, 1.3, TORQUE_NOISE)[0], test)
    saved, out_csv, out_urdf = tmp_path / 'model.yaml', tmp_path / 'p.csv', tmp_path / 'o.urdf'
    assert cli.main(['sysid', 'fit', str(train), '--model', 'rigid-body', '--urdf', str(urdf),
                     '--save', str(saved)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    assert cli.main(['sysid', 'predict', str(saved), str(test), '--csv', str(out_csv),
                     '--json']) == 0, capsys.readouterr().err
    errors = json.loads(capsys.readouterr().out)['joints']
    assert all(errors[j]['rmse'] < 1.1 * TORQUE_NOISE for j in NAMES), errors   # the noise
    assert cli.main(['sysid', 'fit', str(train), '--model', 'rigid-body', '--urdf', str(urdf),
                     '--consistent', '--urdf-out', str(out_urdf)]) == 0, capsys.readouterr().err
    written = pin.buildModelFromUrdf(str(out_urdf))
    assert [written.joints[i].nq for i in range(1, 4)] == [2, 1, 2]     # still continuous
    assert all(written.inertias[i].mass > 0 for i in range(1, 4))


def test_the_live_fit_unwraps_a_continuous_joint_from_batch_to_batch(urdf):
    """Fed the wrapped angles in random batches, it sums what the unwrapped ones give."""
    log, _ = simulated_log(urdf, 20.0, 0.0, TORQUE_NOISE)
    t, angles, *_ = motion(20.0, 0.0)
    fits = []
    for position in (log.position, angles):
        live = rb.LiveRigidBodyFit(rb.urdf_model(urdf))
        bounds = np.cumsum(np.random.default_rng(3).integers(1, 300, len(t)))
        for start, stop in zip(np.r_[0, bounds], bounds):
            if start < len(t):
                live.add(t[start:stop], position[start:stop], log.effort[start:stop])
        fits.append(live.result())
    np.testing.assert_allclose(fits[0].values, fits[1].values, rtol=1e-9, atol=1e-12)
    assert np.all(fits[0].rmse < 1.1 * TORQUE_NOISE)


def test_the_whole_arm_excitation_turns_a_continuous_joint_within_one_turn(urdf):
    """No position limits: the design ranges over its margin of one turn about the start."""
    from arm_kinematics.identification.excitation import EXCITATION_MARGIN, whole_arm_excitation

    design = whole_arm_excitation(rb.urdf_model(urdf), seed=0, candidates=4, refinements=4)
    q = design.evaluate(np.linspace(0.0, design.period, 2000))[0]
    assert np.all(np.isfinite(q))
    assert np.all(np.abs(q[:, CONTINUOUS]) <= EXCITATION_MARGIN * math.pi + 1e-9)
    assert np.all(np.ptp(q, axis=0) > 0.1)                      # every joint moves
