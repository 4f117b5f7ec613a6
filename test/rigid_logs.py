"""
Logs of a rigid-body arm for the identification tests: an arm off its nominal inertials.

Exact Fourier motions with torques from Pinocchio's RNEA plus friction, then seeded white
noise (a real arm is not its CAD: its masses, centres of mass, inertias and friction differ).
"""

from arm_kinematics.core.config import default_config
from arm_kinematics.core.inertials import nominal_inertials
from reference import rigid_body_log

ARM = default_config()
NAMES = ARM.joint_names
NOMINAL = nominal_inertials()
# The arm the logs come from: masses, centres of mass, inertias and friction off the nominal.
TRUE = NOMINAL.replace(
    mass=tuple(m * f for m, f in zip(NOMINAL.mass, (1.1, 0.9, 1.2, 0.85, 1.05))),
    com=tuple((x + 0.01, y - 0.005, z + 0.004) for x, y, z in NOMINAL.com),
    inertia=tuple(tuple(1.3 * v for v in row) for row in NOMINAL.inertia),
    friction=(0.03, 0.05, 0.02, 0.01, 0.005),
    armature=tuple(a * 1.2 for a in NOMINAL.armature))
# The noise and rate: sigma_tau 3 mN m, sigma_q 2e-5 rad, 200 Hz, 64 s of training.
RATE, SECONDS = 200.0, 64.0
POSITION_NOISE, EFFORT_NOISE = 2e-5, 3e-3
PREDICTION_GOAL = 0.005       # RMSE / RMS on an unseen excitation, joints with >= 0.05 N m RMS
CARRYING = 0.05               # [N m] RMS


def exact_log(excitation, inertials=TRUE, *, rate=RATE, seconds=SECONDS, position_noise=0.0,
              effort_noise=0.0, seed=0, velocity=False, velocity_noise=0.0,
              coulomb_velocity=0.0):
    """
    Return (log, true torque, true velocity) of the arm's exact response, then noise.

    velocity=True logs the velocity, with velocity_noise [rad/s]; coulomb_velocity > 0: the
    Coulomb friction is Fc tanh(qd / coulomb_velocity) (:func:`reference.rigid_body_log`).
    """
    log, tau = rigid_body_log(excitation, inertials, ARM, rate=rate, seconds=seconds,
                              position_noise=position_noise, effort_noise=effort_noise,
                              velocity=velocity, velocity_noise=velocity_noise,
                              coulomb_velocity=coulomb_velocity, seed=seed)
    return log, tau, excitation.evaluate(log.times)[1]
