"""
References the tests and the bench check the package against: slow, literal, test-only (no ROS).

Imported by test/ (on pytest's path) and by bench/ (bench/run.py puts test/ on the path):

* :func:`fk_seed_product`: doc/derivation.md's twelve matrices multiplied out, against the closed
  form FK;
* :func:`excitation_log` and :func:`rigid_body_log`: the exact response of the per-joint model
  or of the rigid arm to an excitation, as a log with seeded white noise (synthetic logs for
  the identification);
* :func:`inertials_from_parameters`: standard parameters back to ArmInertials;
* :func:`pseudo_inertia` and :func:`principal_moments`: a link's physical consistency, computed
  apart from the package's solver; :func:`urdf_drive_prediction`: a written URDF's RNEA plus a
  model file's drives, against ``sysid predict``.
"""

from __future__ import annotations

from typing import Optional, Sequence

from arm_kinematics.core import kinematics as kin
from arm_kinematics.core.config import ArmConfig, default_config
from arm_kinematics.core.inertials import ArmInertials
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics
from arm_kinematics.dynamics.rigid_body import RigidBodyArm
from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.identification.excitation import FourierExcitation
from arm_kinematics.logs.joint_log import JointLog
import numpy as np


def fk_seed_product(q: Sequence[float], arm: ArmConfig) -> np.ndarray:
    """
    T_base_tool (4, 4) as the literal product of doc/derivation.md's twelve matrices.

    Slow reference: :func:`~arm_kinematics.core.kinematics.fk_base_to_tool` is the closed form.
    """
    q0, q1, q2, q3, q4 = (float(v) for v in q)
    chain = (
        kin.translation(z=arm.l0), kin.rotation_z(q0),
        kin.rotation_y(q1),
        kin.translation(x=arm.l1), kin.rotation_y(q2),
        kin.translation(y=arm.d1), kin.translation(x=arm.l2), kin.rotation_y(q3),
        kin.translation(y=arm.d1), kin.translation(z=arm.d2), kin.translation(x=arm.l3),
        kin.rotation_x(q4),
    )
    pose = np.eye(4)
    for matrix in chain:
        pose = pose @ matrix
    return pose


def excitation_log(excitation: FourierExcitation, dynamics: Optional[ArmDynamics] = None, *,
                   joint_names: Optional[Sequence[str]] = None, rate: float = 1000.0,
                   seconds: float = 60.0, position_noise: float = 0.0,
                   effort_noise: float = 0.0, velocity: bool = True,
                   seed: int = 0) -> JointLog:
    """
    Return the model's exact response to the excitation as a log, with optional white noise.

    Samples at ``rate`` [Hz] for ``seconds`` from t = 0: q, qd, qdd analytic, tau from
    ArmDynamics.torque; then N(0, position_noise^2) [rad] added to q and N(0, effort_noise^2)
    [N m] to tau, seeded. velocity=False leaves the velocity out (it is then differentiated).
    """
    dynamics = dynamics or load_dynamics()
    times = np.arange(int(round(seconds * rate))) / rate
    q, qd, qdd = excitation.evaluate(times)
    tau = dynamics.torque(q, qd, qdd)
    rng = np.random.default_rng(seed)
    q = q + position_noise * rng.standard_normal(q.shape)
    tau = tau + effort_noise * rng.standard_normal(tau.shape)
    return JointLog(times, tuple(joint_names or default_config().joint_names), q,
                    qd if velocity else None, tau)


def rigid_body_log(excitation: FourierExcitation, inertials, arm: Optional[ArmConfig] = None,
                   *, rate: float = 1000.0, seconds: float = 60.0,
                   position_noise: float = 0.0, effort_noise: float = 0.0,
                   velocity: bool = False, velocity_noise: float = 0.0,
                   coulomb_velocity: float = 0.0, seed: int = 0) -> tuple[JointLog, np.ndarray]:
    """
    Return the rigid arm's exact response to the excitation as a log, and its true torque.

    Samples at ``rate`` [Hz] for ``seconds`` from t = 0: q, qd, qdd analytic, the torque by
    Pinocchio's RNEA of ``inertials`` (an ArmInertials) plus B qd + Fc sign(qd), or Fc
    tanh(qd / coulomb_velocity) when that is > 0 [rad/s] (friction that reverses gradually);
    then seeded white noise on q [rad] and the torque [N m]. velocity=True logs qd too, with
    N(0, velocity_noise^2) [rad/s] on it (drawn after the others: the same seed gives the same
    q and torque). Returns (log, noiseless torque (N, J)).
    """
    arm = arm or default_config()
    times = np.arange(int(round(seconds * rate))) / rate
    q, qd, qdd = excitation.evaluate(times)
    body = RigidBodyArm(arm, inertials)
    tau = np.array([body.inverse_dynamics(*state) for state in zip(q, qd, qdd)])
    tau += body.friction(qd)
    if coulomb_velocity > 0.0:
        coulomb = np.array(inertials.friction)
        tau += coulomb * (np.tanh(qd / coulomb_velocity) - np.sign(qd))
    rng = np.random.default_rng(seed)
    noisy_q = q + position_noise * rng.standard_normal(q.shape)
    noisy_tau = tau + effort_noise * rng.standard_normal(tau.shape)
    measured = qd + velocity_noise * rng.standard_normal(qd.shape) if velocity else None
    return JointLog(times, tuple(arm.joint_names), noisy_q, measured, noisy_tau), tau


def inertials_from_parameters(joint_names: Sequence[str], theta: np.ndarray) -> ArmInertials:
    """
    Return the ArmInertials of standard parameters (inverse of ``rb.standard_parameters``).

    ConfigError (from ArmInertials) when a link is not physical: mass <= 0, an inertia not
    positive definite or breaking the triangle inequality, negative friction.
    """
    count = len(joint_names)
    mass, com, inertia = zip(*rb.link_inertials(theta, count))
    joints = np.asarray(theta[10 * count:13 * count], float).reshape(3, count)
    return ArmInertials(tuple(joint_names), mass, com, inertia,
                        *(tuple(float(v) for v in row) for row in joints))


def pseudo_inertia(link: Sequence[float]) -> np.ndarray:
    """
    Return a link's 4 x 4 pseudo-inertia of its 10 standard parameters (Pinocchio's order).

    (m, m c, ixx, ixy, iyy, ixz, iyz, izz about the link origin): P = [[tr(I)/2 1 - I, m c],
    [(m c)^T, m]] (Wensing, Kim, Slotine 2017), positive semidefinite for a body that exists.
    """
    m, h = float(link[0]), np.asarray(link[1:4], float)
    ixx, ixy, iyy, ixz, iyz, izz = (float(v) for v in link[4:10])
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    out = np.zeros((4, 4))
    out[:3, :3] = np.trace(inertia) / 2.0 * np.eye(3) - inertia
    out[:3, 3] = out[3, :3] = h
    out[3, 3] = m
    return out


def principal_moments(link: Sequence[float]) -> np.ndarray:
    """Return the principal moments (3,) [kg m^2] about the COM of 10 standard parameters."""
    m, h = float(link[0]), np.asarray(link[1:4], float)
    ixx, ixy, iyy, ixz, iyz, izz = (float(v) for v in link[4:10])
    origin = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    c = h / m
    return np.linalg.eigvalsh(origin - m * (c @ c * np.eye(3) - np.outer(c, c)))


def urdf_drive_prediction(urdf_path, saved: dict, log: JointLog) -> np.ndarray:
    """
    Return the torques (N, J) [N m] of a URDF's RNEA plus a model file's drives and biases.

    The links from the URDF alone (Pinocchio's parser and RNEA); the drives from the model
    file ``saved`` (its YAML as a dict): per actuator a = R q, rotor inertia, viscous and
    Coulomb friction acting through R^T, the joints' own friction and the torque bias, with
    Coulomb's tanh(v / friction_velocity) when the file has one, joint side as issue 18
    writes the model. The states are the file's differentiator's, at every sample.
    """
    import pinocchio as pin
    from arm_kinematics.identification.timing import log_states

    model = pin.buildModelFromUrdf(str(urdf_path))
    data = model.createData()
    joints = list(saved['joint_names'])
    assert list(model.names[1:]) == joints, (list(model.names[1:]), joints)
    settings = saved['filter']
    q, qd, qdd = log_states(log.times, log.select(tuple(joints)).position, None,
                            settings['window'], settings['order'], settings['gap_factor'])
    out = np.full(q.shape, np.nan)
    rows = np.all(np.isfinite(q), axis=1)
    out[rows] = [pin.rnea(model, data, *state) for state in zip(q[rows], qd[rows], qdd[rows])]
    standard, drives = saved['standard_parameters'], saved['drives']
    described = drives['transmission']
    if described is None:
        actuators, reduction = joints, np.eye(len(joints))
    else:
        actuators = list(described['actuators'])
        columns = [described['joints'].index(j) for j in joints]
        reduction = np.array(described['reduction'], float)[:, columns]
    velocity = drives['friction_velocity']

    def coulomb(v):
        return np.tanh(v / velocity) if velocity > 0 else np.sign(v)

    def value(name):
        return standard.get(name, 0.0)
    scale = np.max(np.abs(reduction), axis=1)
    for a, name in enumerate(actuators):
        row = reduction[a]
        motion = qd @ row, qdd @ row
        torque = (value(f'{name}.armature') * motion[1] + value(f'{name}.damping') * motion[0]
                  + value(f'{name}.friction') * coulomb(motion[0] / scale[a]))
        out += torque[:, None] * row[None, :]
    for j, name in enumerate(joints):
        out[:, j] += (value(f'{name}.own_damping') * qd[:, j]
                      + value(f'{name}.own_friction') * coulomb(qd[:, j]) + value(f'{name}.bias'))
    return out
