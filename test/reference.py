"""
References the tests and the bench check the package against: slow, literal, test-only (no ROS).

Imported by test/ (on pytest's path) and by bench/ (bench/run.py puts test/ on the path):

* :func:`fk_seed_product`: doc/derivation.md's twelve matrices multiplied out, against the closed
  form FK;
* :func:`excitation_log` and :func:`rigid_body_log`: the exact response of the per-joint model
  or of the rigid arm to an excitation, as a log with seeded white noise (synthetic logs for
  the identification);
* :func:`inertials_from_parameters`: standard parameters back to ArmInertials.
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
