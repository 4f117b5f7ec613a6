"""
Transmissions: actuators driving joints through a reduction R, and the model's drive terms.

R is read from YAML or a URDF's ros2_control; the rigid-body model adds R^T (I_a R qdd + F_v
R qd + F_s sign(R qd)), the joints' own friction and a torque bias per joint.

A synthetic arm whose wrist is a four-bar linkage (one motor turns both wrist joints) and whose
torque sensors are offset is recovered to its true parameters.
"""

import json

from arm_kinematics.cli.main import main
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.identification import model_file, rigid_body as rb, transmission as tr
from arm_kinematics.identification.excitation import fourier_excitation
from arm_kinematics.logs.joint_log import JointLog, LogError, write_csv
import numpy as np
import pinocchio as pin
import pytest
from rigid_logs import ARM, NAMES, TRUE

# The wrist: wrist_pitch by motor 4 alone (50:1), wrist_roll by motor 5 through wrist_pitch too.
WRIST = tr.Transmission(('wrist_pitch', 'wrist_roll'), ('motor_4', 'motor_5'),
                        [[50.0, 0.0], [20.0, 20.0]], [0.0, 0.0])
ROTOR = {'motor_4': 2e-5, 'motor_5': 1.5e-5}            # [kg m^2] at the motor
VISCOUS = {'motor_4': 4e-5, 'motor_5': 3e-5}            # [N m s/rad] at the motor
COULOMB = {'motor_4': 1e-3, 'motor_5': 8e-4}            # [N m] at the motor
OWN = {'wrist_roll': (0.004, 0.006)}                   # the joint's own B [N m s/rad], Fc [N m]
BIAS = np.array([0.05, -0.1, 0.08, 0.02, -0.015])     # [N m] per joint

URDF = """<robot name="r">
  <link name="base"/>
  <ros2_control name="arm" type="system">
    <hardware><plugin>mock_components/GenericSystem</plugin></hardware>
    <transmission name="t1">
      <plugin>transmission_interface/SimpleTransmission</plugin>
      <actuator name="m1" role="actuator1"/>
      <joint name="j1" role="joint1"><mechanical_reduction>-48</mechanical_reduction>
        <offset>0.1</offset></joint>
    </transmission>
    <transmission name="t2">
      <plugin>transmission_interface/DifferentialTransmission</plugin>
      <actuator name="m3" role="actuator2"><mechanical_reduction>3</mechanical_reduction>
      </actuator>
      <actuator name="m2" role="actuator1"><mechanical_reduction>2</mechanical_reduction>
      </actuator>
      <joint name="j2" role="joint1"><mechanical_reduction>1.5</mechanical_reduction></joint>
      <joint name="j3" role="joint2"><mechanical_reduction>0.5</mechanical_reduction></joint>
    </transmission>
    <transmission name="wrist">
      <plugin>transmission_interface/FourBarLinkageTransmission</plugin>
      <actuator name="m5" role="actuator1"><mechanical_reduction>45</mechanical_reduction>
      </actuator>
      <actuator name="m6" role="actuator2"><mechanical_reduction>32</mechanical_reduction>
      </actuator>
      <joint name="j5" role="joint1"><mechanical_reduction>1</mechanical_reduction></joint>
      <joint name="j6" role="joint2"><mechanical_reduction>1</mechanical_reduction></joint>
    </transmission>
  </ros2_control>
</robot>"""


def test_a_urdfs_ros2_control_transmissions_give_their_position_maps():
    """Simple n; differential [[na1 nj1, na1 nj2], [na2 nj1, -na2 nj2]]; four-bar."""
    t = tr.from_urdf(URDF)
    assert t.joints == ('j1', 'j2', 'j3', 'j5', 'j6')
    assert t.actuators == ('m1', 'm2', 'm3', 'm5', 'm6')      # by role, not document order
    expected = np.zeros((5, 5))
    expected[0, 0] = -48.0
    expected[1:3, 1:3] = [[2 * 1.5, 2 * 0.5], [3 * 1.5, -3 * 0.5]]
    expected[3:, 3:] = [[45.0, 0.0], [32.0, 32.0]]            # the TX40's wrist
    np.testing.assert_array_equal(t.reduction, expected)
    np.testing.assert_array_equal(t.offsets, [0.1, 0, 0, 0, 0])
    assert tr.from_urdf('<robot name="r"><link name="a"/></robot>') is None


def test_a_yaml_transmission_and_the_urdfs_merge_the_yaml_winning(tmp_path):
    path = tmp_path / 't.yaml'
    path.write_text('joints: [j5, j6]\nactuators: [a5, a6]\nreduction:\n  - [45, 0]\n'
                    '  - [-32, 32]\n')
    warnings = []
    merged = tr.merge(tr.load_yaml(path), tr.from_urdf(URDF), warnings)
    assert merged.joints == ('j5', 'j6', 'j1', 'j2', 'j3')
    np.testing.assert_array_equal(merged.reduction[:2, :2], [[45, 0], [-32, 32]])
    assert len(warnings) == 1 and 'j5, j6' in warnings[0] and 'file wins' in warnings[0]
    whole = tr.complete(merged, ('j1', 'j2', 'j3', 'j4', 'j5', 'j6'))
    assert whole.actuators[-1] == 'j4_actuator' and whole.reduction[-1, 3] == 1.0
    urdf = tmp_path / 'r.urdf'
    urdf.write_text(URDF)
    loaded = []                 # the files by path, as sysid fit and sysid_node read them
    assert tr.load(path, urdf, loaded).to_dict() == merged.to_dict() and loaded == warnings
    assert tr.load(None, urdf).joints == tr.from_urdf(URDF).joints and tr.load() is None
    with pytest.raises(tr.TransmissionError, match='cannot read the URDF .*absent.urdf'):
        tr.load(path, tmp_path / 'absent.urdf')


@pytest.mark.parametrize('text, match', [
    ('joints: [a]\nactuators: [m]\nreduction: [[0]]\n', 'singular'),
    ('joints: [a, b]\nactuators: [m, n]\nreduction: [[1, 2], [2, 4]]\n', 'singular'),
    ('joints: [a, b]\nactuators: [m]\nreduction: [[1, 2]]\n', 'square'),
    ('joints: [a]\nactuators: [m]\nreduction: [[1, 2]]\n', 'one value per joint'),
    ('joints: [a, a]\nactuators: [m, n]\nreduction: [[1, 0], [0, 1]]\n', 'named twice'),
    ('joints: [a]\nactuators: [m]\n', 'missing reduction'),
    ('joints: [a]\nactuators: [m]\nreduction: [[1]]\ngear: 3\n', 'unknown key'),
])
def test_a_bad_transmission_file_is_refused_naming_the_problem(tmp_path, text, match):
    path = tmp_path / 't.yaml'
    path.write_text(text)
    with pytest.raises(tr.TransmissionError, match=match):
        tr.load_yaml(path)


def test_a_bad_urdf_transmission_is_refused_naming_it():
    bad = URDF.replace('SimpleTransmission', 'HarmonicTransmission')
    with pytest.raises(tr.TransmissionError, match="'t1'.*HarmonicTransmission"):
        tr.from_urdf(bad)
    with pytest.raises(tr.TransmissionError, match='does not have'):
        tr.complete(tr.from_urdf(URDF), ('j1', 'j2'))


def test_without_a_transmission_the_drive_columns_are_todays_and_a_diagonal_one_scales_them():
    model = rb.arm_model(ARM)
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-2, 2, (30, 5)) for _ in range(3))
    today = rb.Regressor(model)(q, qd, qdd)
    assert rb.Regressor(model).names == rb.standard_names(model)
    np.testing.assert_array_equal(rb.Regressor(model, tr.identity(NAMES))(q, qd, qdd), today)
    n = np.array([32.0, -48.0, 45.0, 10.0, 20.0])
    scaled = rb.Regressor(model, tr.Transmission(NAMES, tuple(f'm{k}' for k in range(5)),
                                                 np.diag(n), np.zeros(5)))
    assert len(scaled.own) == 0                  # each joint's friction is its motor's
    y = scaled(q, qd, qdd)
    np.testing.assert_allclose(y[:, :, :50], today[:, :, :50], rtol=1e-14)
    factor = np.concatenate((n ** 2, n ** 2, np.abs(n)))
    np.testing.assert_allclose(y[:, :, 50:65], today[:, :, 50:65] * factor, rtol=1e-14)


def true_parameters(regressor):
    """Return the synthetic arm's standard parameters in the regressor's order."""
    theta = dict(zip(rb.standard_names(regressor.model), rb.standard_parameters(TRUE)))
    for p, table in (('armature', ROTOR), ('damping', VISCOUS), ('friction', COULOMB)):
        for motor, value in table.items():
            theta[f'{motor}.{p}'] = value
        for joint in ('base_yaw', 'shoulder', 'elbow'):      # 1:1, the joint's own values
            theta[f'{joint}_actuator.{p}'] = theta[f'{joint}.{p}']
    for joint, (damping, friction) in OWN.items():
        theta[f'{joint}.own_damping'], theta[f'{joint}.own_friction'] = damping, friction
    for joint, bias in zip(NAMES, BIAS):
        theta[f'{joint}.bias'] = bias
    return np.array([theta[name] for name in regressor.names])


def coupled_log(excitation, seconds, seed, effort_noise=0.0, rate=200.0):
    """Return the arm with the four-bar wrist, its drives and offsets: exact motion, torque."""
    times = np.arange(int(seconds * rate)) / rate
    q, qd, qdd = excitation.evaluate(times)
    regressor = rb.Regressor(rb.arm_model(ARM), WRIST, bias=True)
    theta = true_parameters(regressor)
    tau = regressor(q, qd, qdd) @ theta
    # independently: RNEA of the links, plus the drives written out
    body = RigidBodyArm(ARM, TRUE.replace(armature=(0.0,) * 5, damping=(0.0,) * 5,
                                          friction=(0.0,) * 5))
    check = np.array([body.inverse_dynamics(*s) for s in zip(q[:50], qd[:50], qdd[:50])])
    whole = tr.complete(WRIST, NAMES)
    r = whole.reduction
    index = {a: k for k, a in enumerate(whole.actuators)}
    ia, fv, fs = (np.array([theta[regressor.names.index(f'{a}.{p}')] for a in whole.actuators])
                  for p in ('armature', 'damping', 'friction'))
    check += ((qdd[:50] @ r.T) * ia + (qd[:50] @ r.T) * fv + np.sign(qd[:50] @ r.T) * fs) @ r
    check[:, 4] += OWN['wrist_roll'][0] * qd[:50, 4] + OWN['wrist_roll'][1] * np.sign(
        qd[:50, 4])
    check += BIAS
    np.testing.assert_allclose(tau[:50], check, atol=1e-12)
    assert index['motor_5'] == 1
    rng = np.random.default_rng(seed)
    log = JointLog(times, NAMES, q, None, tau + effort_noise * rng.standard_normal(tau.shape))
    return log, tau, qd


@pytest.fixture(scope='module')
def coupled():
    training, unseen = (fourier_excitation(seed=s) for s in (1, 2))
    return coupled_log(training, 30.0, 1), coupled_log(unseen, 20.0, 2)


def test_a_coupled_arm_with_offsets_is_recovered_to_its_true_parameters(coupled):
    (log, _, _), (test, truth, velocity) = coupled
    fit = rb.fit_rigid_body(log, transmission=WRIST)
    regressor = rb.Regressor(rb.arm_model(ARM), WRIST, bias=True)
    assert fit.base.names == regressor.names
    true = fit.base.project(true_parameters(regressor))
    # the filtered equation holds to the window's smoothing; Coulomb unknown at rest
    assert np.all(np.abs(fit.values - true) <= 1e-3 * np.abs(true) + 1e-5), fit.values - true
    leading = [fit.base.names[c] for c in fit.base.independent]
    for joint, bias in zip(NAMES, BIAS):         # each bias a base parameter of its own
        k = leading.index(f'{joint}.bias')
        assert fit.base.describe()[k] == f'{joint}.bias'
        assert fit.values[k] == pytest.approx(bias, abs=1e-4)
    assert 'wrist_roll.own_friction' in leading  # the coupling tells it from motor 5's
    predicted = rb.predict_log(fit, test)
    moving = np.abs(velocity) > rb.SIGN_VELOCITY
    error = np.sqrt(np.mean(np.where(moving, predicted - truth, 0.0) ** 2, axis=0))
    assert np.all(error / np.sqrt(np.mean(truth ** 2, axis=0)) < 1e-3)
    terms = {t['name']: t for t in rb.drive_report(fit)}
    assert set(terms['motor_5.armature']['reflected']) == {'wrist_pitch', 'wrist_roll'}


def test_the_model_without_its_coupled_terms_cannot_predict_the_coupled_arm(coupled):
    """Without the transmission (or the bias) the same log fits worse: the terms matter."""
    (log, _, _), (test, truth, _) = coupled
    full = rb.predict_log(rb.fit_rigid_body(log, transmission=WRIST), test)
    plain = rb.predict_log(rb.fit_rigid_body(log, bias=False), test)
    rms = np.sqrt(np.mean(truth ** 2, axis=0))
    full_error = np.sqrt(np.mean((full - truth) ** 2, axis=0)) / rms
    plain_error = np.sqrt(np.mean((plain - truth) ** 2, axis=0)) / rms
    assert np.all(plain_error[[0, 3, 4]] > 5 * full_error[[0, 3, 4]]), (plain_error, full_error)


def test_no_armature_fits_no_rotor_inertia(coupled):
    (log, _, _), _ = coupled
    fit = rb.fit_rigid_body(log, transmission=WRIST, armature=False)
    assert not any(n.endswith('.armature') for n in fit.base.names)
    assert fit.settings['armature'] is False


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_sysid_fit_takes_a_transmission_saves_it_and_predict_uses_it(coupled, tmp_path,
                                                                     capsys):
    (log, _, _), (test, truth, _) = coupled
    train, unseen = tmp_path / 'train.csv', tmp_path / 'test.csv'
    write_csv(log, train)
    write_csv(test, unseen)
    wrist = tmp_path / 'wrist.yaml'
    wrist.write_text(json.dumps(WRIST.to_dict()))        # JSON is YAML
    saved, out = tmp_path / 'm.yaml', tmp_path / 'p.csv'
    code, text, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body',
                          '--transmission', wrist, '--save', saved)
    assert code == 0, err
    assert 'motor_5.armature' in text and 'reflected: wrist_pitch' in text
    loaded = model_file.load_model(saved)
    assert loaded.fit.transmission.actuators[:2] == ('motor_4', 'motor_5')
    np.testing.assert_allclose(loaded.predict(test), rb.predict_log(
        rb.fit_rigid_body(log, transmission=WRIST), test), rtol=1e-9, atol=1e-9)
    code, text, err = run(capsys, 'sysid', 'predict', saved, unseen, '--csv', out, '--json')
    assert code == 0, err
    ratios = [e['ratio'] for e in json.loads(text)['joints'].values()]
    assert max(ratios) < 0.03, ratios          # every sample, resting ones (stiction) too
    code, text, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body', '--no-bias',
                          '--json')
    assert code == 0 and json.loads(text)['drives']['bias'] is False, err


@pytest.mark.parametrize('yaml_text, match', [
    ('joints: [wrist_roll, gripper]\nactuators: [a, b]\nreduction: [[1, 0], [0, 1]]\n',
     'gripper'),
    ('joints: [wrist_pitch, wrist_roll]\nactuators: [a, b]\nreduction: [[1, 1], [2, 2]]\n',
     'singular'),
])
def test_sysid_fit_refuses_a_bad_transmission_with_exit_2(coupled, tmp_path, capsys,
                                                          yaml_text, match):
    train, wrist = tmp_path / 'train.csv', tmp_path / 'w.yaml'
    write_csv(coupled[0][0].rows(slice(0, 2000)), train)
    wrist.write_text(yaml_text)
    code, _, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body',
                       '--transmission', wrist)
    assert code == 2 and match in err and 'Traceback' not in err, err


def test_a_log_missing_an_actuated_joint_is_refused_naming_it(coupled, tmp_path, capsys):
    log = coupled[0][0].select(NAMES[:4])
    with pytest.raises(LogError, match=r'wrist_roll \(driven by motor_5\)'):
        rb.fit_rigid_body(log, transmission=WRIST)
    train, wrist = tmp_path / 'train.csv', tmp_path / 'w.yaml'
    write_csv(log, train)
    wrist.write_text(json.dumps(WRIST.to_dict()))
    code, _, err = run(capsys, 'sysid', 'fit', train, '--model', 'rigid-body',
                       '--transmission', wrist)
    assert code == 2 and 'wrist_roll' in err, err


def test_a_joint_of_several_degrees_of_freedom_is_refused_naming_it(tmp_path):
    """A planar joint (nv 3): refused by name, never a broadcast error (continuous: fitted)."""
    path = tmp_path / 'c.urdf'
    path.write_text('<robot name="c"><link name="a"/><link name="b"><inertial><mass value="1"/>'
                    '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>'
                    '</link><joint name="slide" type="planar"><parent link="a"/>'
                    '<child link="b"/><axis xyz="0 0 1"/></joint></robot>')
    with pytest.raises(ValueError, match='slide are not 1-DoF'):
        rb.urdf_model(path)
    with pytest.raises(ValueError, match='slide are not 1-DoF'):
        rb.Regressor(pin.buildModelFromUrdf(str(path)))
