"""
The arm as a rigid-body system: a Pinocchio model of its inertial parameters (no ROS import).

The inertial parameters are :class:`~arm_kinematics.core.inertials.ArmInertials`: per moving
link (``<joint>_link``) mass m [kg], centre of mass c [m] and inertia about it [kg m^2]; per
joint the rotor inertia through the gearbox ``armature`` [kg m^2], viscous friction
``damping`` B [N m s/rad], Coulomb friction ``friction`` Fc [N m]. The equation of motion::

    (M(q) + diag(armature)) qdd + C(q, qd) qd + g(q) + B qd + Fc sign(qd) = tau

M is the links' joint-space inertia, C q̇ the Coriolis and centrifugal torques, g(q) the
torque that holds the arm still against gravity (9.81 m/s^2 along -z of base_link), tau the
motor torques [N m]. Pinocchio computes every term but friction, which ABA and RNEA do not model
(:meth:`RigidBodyArm.friction` gives it); ``mass_matrix``, ``inverse_dynamics`` and
``forward_dynamics`` include the armature (``model.armature``).

Sign of gravity: a positive shoulder, elbow or wrist pitch angle tips its link down (``Ry`` turns
x towards -z), so gravity pulls those joints towards positive angles and the torque that holds
a link level is negative. At the hold pose of doc/derivation.md's protocol (every joint at 0: the
arm horizontal) the packaged arm needs g_shoulder = -0.882 N m.

The model is built from :class:`~arm_kinematics.core.config.ArmConfig` and
:class:`~arm_kinematics.core.inertials.ArmInertials` (not from URDF text), with the joints where
:func:`arm_kinematics.core.urdf.joint_origins` puts them; the URDF is written from the same
two objects, and a test loads it back into Pinocchio to compare.

Parameters: those of :mod:`arm_kinematics.core.inertials`. ``config/arm.yaml`` holds the
nominal arm (no prefix, :func:`~arm_kinematics.core.inertials.nominal_inertials`); the mock
arm's truth in ``config/mock_hardware.yaml`` carries the prefix ``dynamics.``
(:func:`load_true_inertials`).
"""

from __future__ import annotations

import math
import pathlib
from typing import NamedTuple, Optional, Sequence

from arm_kinematics.core.config import ArmConfig, ConfigError, default_mock_config_path
from arm_kinematics.core.inertials import (
    ArmInertials, link_name, LINK_PREFIX, load_inertials)
from arm_kinematics.core.names import MOCK_HARDWARE_NODE, TOOL_FRAME
from arm_kinematics.core.urdf import joint_origins
from arm_kinematics.dynamics.per_joint import ArmDynamics
import numpy as np
import pinocchio as pin

GRAVITY_M_S2 = 9.81                      # along -z of base_link [m/s^2]
# The mock arm's true values carry this prefix before the parameter names of
# arm_kinematics.core.inertials (inertial.mass, joint_dynamics.damping, ...).
TRUTH_PREFIX = 'dynamics.'
# Pinocchio's joint models, by the axis urdf.joint_origins gives.
_JOINT_MODELS = {(1, 0, 0): pin.JointModelRX, (0, 1, 0): pin.JointModelRY,
                 (0, 0, 1): pin.JointModelRZ}


# ---------------------------------------------------------------------------------------------
# The mock arm's truth
# ---------------------------------------------------------------------------------------------

# The packaged mock arm parameter file (``config/mock_hardware.yaml``).
default_truth_path = default_mock_config_path


def load_true_inertials(path: str | pathlib.Path | None = None,
                        node_key: str = MOCK_HARDWARE_NODE) -> ArmInertials:
    """Load the mock arm's true inertials (``dynamics.inertial.*``, ``dynamics.joint_*``)."""
    return load_inertials(path or default_truth_path(), node_key, TRUTH_PREFIX)


# ---------------------------------------------------------------------------------------------
# The Pinocchio model
# ---------------------------------------------------------------------------------------------

def build_model(arm: ArmConfig, inertials: ArmInertials) -> pin.Model:
    """
    Return the arm's Pinocchio model, built joint by joint from the configuration.

    Joint ``i`` (named as in arm.joint_names, revolute about the chain's axis) sits at
    ``joint_origins(arm)[i]`` in its parent's frame and carries link ``i``'s inertia; the
    frames are the joints, the links (``<joint>_link``) and ``tool0`` (on the last joint's
    origin, the tool point). ``model.armature``, ``model.damping``, ``model.friction`` and the
    limits are set from the configuration; gravity is 9.81 m/s^2 along -z.
    """
    if tuple(inertials.joint_names) != tuple(arm.joint_names):
        raise ConfigError(f'inertials are for joints {inertials.joint_names}, the arm has '
                          f'{arm.joint_names}')
    model = pin.Model()
    model.name = 'arm_kinematics'
    parent = 0
    parent_frame = 0
    for index, (name, (xyz, axis)) in enumerate(zip(arm.joint_names, joint_origins(arm))):
        placement = pin.SE3(np.eye(3), np.array(xyz, dtype=float))
        joint = model.addJoint(
            parent, _JOINT_MODELS[tuple(axis)](), placement, name,
            np.array([arm.effort[index]]), np.array([arm.velocity[index]]),
            np.array([arm.lower[index]]), np.array([arm.upper[index]]))
        joint_frame = model.addJointFrame(joint, parent_frame)
        model.appendBodyToJoint(
            joint, pin.Inertia(inertials.mass[index], np.array(inertials.com[index]),
                               inertials.inertia_matrix(index)), pin.SE3.Identity())
        parent_frame = model.addBodyFrame(link_name(name), joint, pin.SE3.Identity(),
                                          joint_frame)
        parent = joint
    model.addFrame(pin.Frame(TOOL_FRAME, parent, parent_frame, pin.SE3.Identity(),
                             pin.FrameType.OP_FRAME))
    model.armature = np.array(inertials.armature)
    model.damping = np.array(inertials.damping)
    model.friction = np.array(inertials.friction)
    model.gravity = pin.Motion(np.array((0.0, 0.0, -GRAVITY_M_S2)), np.zeros(3))
    return model


class JointFigures(NamedTuple):
    """What each joint alone feels at a pose, the others held: doc/derivation.md's figures."""

    holding_torque: np.ndarray    # g(q) [N m]
    damping: np.ndarray           # B [N m s/rad]
    inertia: np.ndarray           # M_ii(q) + armature_i [kg m^2]


class RigidBodyArm:
    """
    The arm's dynamics on its Pinocchio model, one ``pin.Data`` reused by every call.

    Vectors are (5,) in joint order: q [rad], v [rad/s], a [rad/s^2], tau [N m]. Every result
    is a new array (Pinocchio's bindings copy), so callers may keep it.
    """

    def __init__(self, arm: ArmConfig, inertials: ArmInertials) -> None:
        self.arm, self.inertials = arm, inertials
        self.model = build_model(arm, inertials)
        self.data = self.model.createData()
        self.damping = np.array(inertials.damping)
        self.coulomb = np.array(inertials.friction)
        self.armature = np.array(inertials.armature)
        self.has_coulomb = bool(np.any(self.coulomb > 0.0))
        self._tool = self.model.getFrameId(TOOL_FRAME)
        # Pinocchio 4's bindings return crba's and computeMinverse's matrices whole; fill the
        # lower triangle ourselves only where a version leaves it out.
        probe = np.linspace(0.3, 1.5, self.model.nv)
        self._complete = all(np.array_equal(m, m.T) for m in (
            pin.crba(self.model, self.data, probe),
            pin.computeMinverse(self.model, self.data, probe)))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return g(q) [N m], the torque that holds the arm still at q."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return the joint-space inertia M(q) + diag(armature) (5, 5) [kg m^2], symmetric."""
        matrix = pin.crba(self.model, self.data, q)
        return matrix if self._complete else _symmetric(matrix)

    def inverse_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Return the inverse of :meth:`mass_matrix` (5, 5), symmetric."""
        matrix = pin.computeMinverse(self.model, self.data, q)
        return matrix if self._complete else _symmetric(matrix)

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return C(q, v) v + g(q) [N m]."""
        return pin.nonLinearEffects(self.model, self.data, q, v)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Return the torque (M + armature) a + C v + g [N m] (RNEA), friction not included."""
        return pin.rnea(self.model, self.data, q, v, a)

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return the acceleration under tau [N m] (ABA); subtract friction from tau first."""
        return pin.aba(self.model, self.data, q, v, tau)

    def friction(self, v: np.ndarray) -> np.ndarray:
        """Return the joints' friction torque B v + Fc sign(v) [N m] (what ABA leaves out)."""
        if self.has_coulomb:
            return self.damping * v + self.coulomb * np.sign(v)
        return self.damping * v

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Return the kinetic energy of links and rotors, 1/2 v' (M + armature) v [J]."""
        return 0.5 * float(v @ self.mass_matrix(q) @ v)

    def potential_energy(self, q: np.ndarray) -> float:
        """Return the links' potential energy, sum of m g z_com [J] (zero at z = 0)."""
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def tool_pose(self, q: np.ndarray) -> np.ndarray:
        """Return T_base_tool (4, 4) of Pinocchio's tool0 frame, for checks against our FK."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self._tool].homogeneous.copy()

    def joint_figures(self, q: np.ndarray) -> JointFigures:
        """
        Return each joint's holding torque, damping and effective inertia at rest at q.

        Effective inertia: the joint moving alone while the others are held still (by their
        position controllers) feels M_ii(q) + armature_i.
        """
        q = np.asarray(q, dtype=float)
        return JointFigures(self.gravity(q), self.damping.copy(),
                            np.diag(self.mass_matrix(q)).copy())

    def per_joint_equivalent(self, pose: Optional[Sequence[float]] = None) -> ArmDynamics:
        """
        Return doc/derivation.md's per-joint model that this arm is exactly, joint by joint.

        Joint i moving alone about ``pose`` (default: every joint at 0, doc/derivation.md's hold
        pose), the others held there, obeys ``tau = I qdd + B qd + gc cos q + gs sin q + Fc
        sign(qd)`` exactly: I = M_ii + armature_i (M_ii does not depend on q_i), B and Fc the
        joint's friction, and gravity's torque about the joint a sinusoid of q_i, so that gc
        = g_i with q_i = 0 and gs = g_i with q_i = pi/2 (the others at ``pose``).
        """
        q = np.zeros(self.model.nq) if pose is None else np.array(pose, dtype=float)
        gc, gs = np.empty(self.model.nq), np.empty(self.model.nq)
        for i in range(self.model.nq):
            at = q.copy()
            at[i] = 0.0
            gc[i] = self.gravity(at)[i]
            at[i] = 0.5 * math.pi
            gs[i] = self.gravity(at)[i]
        return ArmDynamics(inertia=tuple(np.diag(self.mass_matrix(q))), damping=self.damping,
                           gravity_cos=tuple(gc), gravity_sin=tuple(gs), coulomb=self.coulomb)


def _symmetric(matrix: np.ndarray) -> np.ndarray:
    """Return the symmetric matrix whose upper triangle ``matrix`` holds."""
    upper = np.triu(matrix)
    return upper + np.triu(upper, 1).T


def format_inertials(inertials: ArmInertials) -> str:
    """Return a text table of the inertial parameters, one row per link and joint."""
    header = ('link', 'mass [kg]', 'com x y z [m]', 'ixx ixy ixz iyy iyz izz [kg m2]',
              'armature', 'damping', 'friction')
    rows = [header]
    for index, link in enumerate(inertials.link_names):
        rows.append((link, f'{inertials.mass[index]:.10g}',
                     ' '.join(f'{v:.10g}' for v in inertials.com[index]),
                     ' '.join(f'{v:.10g}' for v in inertials.inertia[index]),
                     f'{inertials.armature[index]:.10g}', f'{inertials.damping[index]:.10g}',
                     f'{inertials.friction[index]:.10g}'))
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = ['  '.join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip()
             for row in rows]
    lines.append('per joint: armature [kg m2] (rotor through the gearbox), damping '
                 '[N m s/rad], friction (Coulomb) [N m]; inertia about the COM')
    return '\n'.join(lines)


class RigidBodyPlant:
    """
    The mock's plant ``rigid-body``: the arm as linked rigid bodies (:class:`RigidBodyArm`).

    Its truth is an :class:`~arm_kinematics.core.inertials.ArmInertials`, the mock's
    parameters ``dynamics.inertial.*`` and ``dynamics.joint_dynamics.*`` (TRUTH_PREFIX).
    """

    name = 'rigid-body'
    truth = 'inertials'

    @staticmethod
    def describe(name: str) -> str:
        """Return the description of one of the truth's parameters."""
        key = name.rpartition('.')[2]
        if name.startswith(TRUTH_PREFIX + LINK_PREFIX):
            unit = (' [kg]' if key == 'mass' else ' [m], link frame' if key.startswith('com')
                    else ' [kg m^2], about the COM')
            return f'rigid-body: true {key} per moving link (joint order){unit}'
        return f'rigid-body: true {key} per joint ' + {
            'armature': '(rotor inertia through the gearbox) [kg m^2]',
            'damping': '(viscous friction) [N m s/rad]',
            'friction': '(Coulomb friction) [N m]'}[key]

    def parameters(self) -> dict[str, tuple[object, str]]:
        """Return the parameters of the truth: name -> (packaged default, description)."""
        return {name: (default, self.describe(name))
                for name, default in load_true_inertials().to_parameters(TRUTH_PREFIX).items()}

    def from_parameters(self, values, arm: ArmConfig) -> ArmInertials:
        """Return the truth of the parameters' values (ConfigError naming a bad one)."""
        return ArmInertials.from_parameters(values, TRUTH_PREFIX, arm.joint_names)

    def build(self, arm: ArmConfig, truth: Optional[ArmInertials] = None) -> RigidBodyArm:
        """Return the plant (``truth`` None: the packaged one)."""
        return RigidBodyArm(arm, truth if truth is not None else load_true_inertials())

    def per_joint(self, arm: ArmConfig, truth: ArmInertials) -> ArmDynamics:
        """Return the arm's exact per-joint model at the hold pose (every joint at 0)."""
        return RigidBodyArm(arm, truth).per_joint_equivalent()

    def report(self, arm: ArmConfig, truth: ArmInertials) -> list[str]:
        """Return the inertials' table and each joint's figures at the hold pose (lines)."""
        figures = RigidBodyArm(arm, truth).joint_figures(np.zeros(len(arm.joint_names)))
        lines = [format_inertials(truth),
                 'at the hold pose (every joint at 0), each joint alone, the others held:',
                 f'{"joint":<14}{"g(q) [N m]":>14}{"B [N m s]":>14}{"M_ii+arm":>14}']
        for index, name in enumerate(arm.joint_names):
            lines.append(f'{name:<14}' + ''.join(f'{c[index]:>14.6g}' for c in figures))
        return lines
