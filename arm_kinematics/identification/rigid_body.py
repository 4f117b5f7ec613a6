"""
Identification of the whole arm as one rigid body: its base parameters (numpy + Pinocchio, no ROS).

The model (:mod:`arm_kinematics.dynamics.rigid_body`) is linear in its standard parameters::

    tau = Y(q, qd, qdd) theta,   Y = [Y_links  diag(qdd)  diag(qd)  diag(sign qd)]

``Y_links`` is Pinocchio's joint-torque regressor of the configured kinematics (10 parameters
per link, Pinocchio's order: m, m c_x, m c_y, m c_z, then the inertia about the joint frame's
origin ixx, ixy, iyy, ixz, iyz, izz, link frame axes); then per joint the armature, viscous
friction B and Coulomb friction Fc: 13 per joint, 65 for the arm (:func:`standard_names`).

Not all 65 can be told apart by any motion of a fixed-base arm: the base's yaw link is seen only
through its izz (plus armature), a link's mass partly through the links before it, and so on.
:func:`base_parameters` finds the identifiable set numerically (Gautier's method): the
regressor of random states within the limits, a QR decomposition with column pivoting, rank by
a relative tolerance; the independent columns' parameters absorb the dependent ones, ``base_k =
theta_k + sum_d beta_kd theta_d`` (:meth:`BaseParameters.describe` prints each combination).
For this arm 42 base parameters remain; the README lists what each combines.

The equation is fitted at window centres every window / SG_OUTPUTS_PER_WINDOW samples of each
segment between gaps (a step over HOLE_GAP_FACTOR median steps: jitter and holes of up to
HOLE_SAMPLES missing samples do not cut, :mod:`~arm_kinematics.identification.timing`): q, qd
and qdd are Savitzky-Golay estimates (order SG_ORDER over SG_WINDOW s) from the position, on
the samples' true times where the steps are uneven, tau and sign(qd) are smoothed by the same
window's order-0 kernel, so every term sees one filter. qd is the fit's own estimate
everywhere, Coulomb's sign and prediction included (:func:`fit_velocity`): a logged velocity is
not used, its noise would flip the sign at every reversal. The data choose the window (held-out
prediction of the raw torque, :func:`choose_window`: a noisy 5 kHz drive moving fast needs a
shorter one than the simulated arm) and the Coulomb model (a sharp sign, or tanh(v / v_s) where
the friction reverses gradually, :func:`_friction_velocity`). Then weighted least squares, each
joint's rows weighted by the inverse of its residual variance (two passes); optionally Huber
(robust=True) on the raw torque samples: each clipped to the model's torque +- HUBER_K robust
scales before the filter spreads it, and the fit repeated. The filtered residuals are
correlated over a window, so the covariance is the sandwich A^-1 S A^-1 with S summed over the
lags the window spans (exact support, nothing beyond). The normal equations are accumulated
chunk by chunk: memory does not grow with the log. Units: rad, rad/s, rad/s^2, N m, s; frames
as in the URDF (base_link, z up).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Callable, Iterator, Optional

from arm_kinematics.core.config import ArmConfig, default_config, finite_or_none
from arm_kinematics.core.inertials import ArmInertials, link_name, nominal_inertials
from arm_kinematics.dynamics.rigid_body import build_model, GRAVITY_M_S2
from arm_kinematics.identification.consistent import consistent_parameters, UNIT_SHARE
from arm_kinematics.identification.filters import (
    filter_decimate, GAP_FACTOR, make_segment, MIN_DEGREES_OF_FREEDOM,
    savgol_kernel, Segment, SG_ORDER, SG_WINDOW, split_segments)
from arm_kinematics.identification.timing import (
    centre_states, HOLE_GAP_FACTOR, is_uniform, log_states, segment_states)
from arm_kinematics.identification.transmission import complete, Transmission
from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np
import pinocchio as pin

LINK_PARAMETERS = ('m', 'mx', 'my', 'mz', 'ixx', 'ixy', 'iyy', 'ixz', 'iyz', 'izz')
JOINT_PARAMETERS = ('armature', 'damping', 'friction')
OWN_FRICTION = ('own_damping', 'own_friction')   # a joint's output-side friction
BIAS = 'bias'                 # a joint's constant torque [N m] (sensor or current offset)
MODEL_NAME = 'rigid-body'
SIGN_VELOCITY = 1e-3          # [rad/s]: slower, the sign of qd (and so Coulomb) is unknown
BASE_SAMPLES = 400            # random states whose stacked regressor gives the base parameters
BASE_SEED = 0
RANK_TOLERANCE = 1e-8         # |R_kk| / |R_00| below this: column k depends on the others
BETA_ZERO = 1e-10             # |beta| below this is printed as no contribution
# The smooth Coulomb model's candidate reversal velocities [rad/s] (0: sign), and the share
# of the weighted residual a smooth one must save to be chosen.
FRICTION_VELOCITIES = (0.0, 0.01, 0.03, 0.1)
FRICTION_GAIN = 0.01
# The differentiator's candidate windows [s] (the data choose, :func:`choose_window`), the
# blocks of the log they are cross-validated on, and the share of the held-out error a
# window other than SG_WINDOW must save to be chosen.
WINDOW_CANDIDATES = (SG_WINDOW, SG_WINDOW / 2, SG_WINDOW / 4)
WINDOW_BLOCKS = 16
WINDOW_BLOCK_WINDOWS = 2
WINDOW_SCORE_SAMPLES = 4000    # held-out samples scored at most (evenly spread)
WINDOW_GAIN = 0.02
LIVE_GAP_FACTOR = 1.5         # the live fit: a step over this many median steps is a gap
CHUNK_CENTRES = 4096          # window centres per chunk of the normal equations
CACHE_BYTES = 32 * 2 ** 20    # a fit keeps a log's chunks for its next pass up to this size
HUBER_K = 1.345               # Huber threshold [residual scales]
HUBER_ITERATIONS = 20
HUBER_TOLERANCE = 1e-3        # IRLS stops when no base parameter moves more than this x stderr
MAD_SCALE = 1.482602218505602  # median absolute deviation -> standard deviation (normal)
Z95 = 1.959963984540054
# The live fit: below this smallest over largest eigenvalue of the unit-scaled normal equations
# (a regressor condition of 1e6) the data do not yet determine every base parameter.
EXCITATION_TOLERANCE = 1e-12
SIGMA_FLOOR = 1e-9            # [N m]: a joint's residual scale is taken as at least this
SCALE_QUANTILE = 0.99         # a joint without a velocity limit: this quantile of its speed
# Pinocchio's continuous joints (cos, sin) and the revolute ones they become (revolute_model)
_UNBOUNDED = {'JointModelRUBX': pin.JointModelRX, 'JointModelRUBY': pin.JointModelRY,
              'JointModelRUBZ': pin.JointModelRZ}
_REVOLUTE = ('JointModelRX', 'JointModelRY', 'JointModelRZ', 'JointModelRevoluteUnaligned')
# A model's per-velocity vectors, copied as they are by revolute_model: Pinocchio 3's names,
# then 4's (where 3's are aliases), each where the model has it
_VELOCITY_VECTORS = ('effortLimit', 'velocityLimit', 'friction', 'armature', 'damping',
                     'lowerEffortLimit', 'upperEffortLimit', 'lowerVelocityLimit',
                     'upperVelocityLimit', 'lowerDryFrictionLimit', 'upperDryFrictionLimit')


def arm_model(arm: Optional[ArmConfig] = None) -> pin.Model:
    """Return the Pinocchio model of the configured arm with its nominal inertials."""
    arm = arm or default_config()
    return build_model(arm, nominal_inertials().replace(joint_names=arm.joint_names))


def urdf_model(path: str | pathlib.Path) -> pin.Model:
    """
    Return the Pinocchio model of a URDF file: a fixed-base chain of 1-DoF joints.

    Continuous joints become revolute ones without position limits (:func:`revolute_model`).
    ValueError naming the problem when the file cannot be read or holds other joints.
    """
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (OSError, ValueError, RuntimeError) as error:
        raise ValueError(f'cannot read the URDF {path}: {error}') from error
    model = revolute_model(model, f'the URDF {path}')
    model.gravity = pin.Motion(np.array((0.0, 0.0, -GRAVITY_M_S2)), np.zeros(3))
    return model


def revolute_model(model: pin.Model, where: str = 'the model') -> pin.Model:
    """
    Return the model with each continuous joint as a revolute one without position limits.

    Pinocchio's continuous joint (URDF ``continuous``) is configured by (cos, sin): nq 2, nv 1,
    while a log holds one angle. Its dynamics are the revolute joint's about the same axis, so
    that is the joint here, limits -inf..inf (:func:`continuous_joints` finds them again; the
    fits unwrap their logged angle). Placements, inertias, frames, limits, armature and
    friction are kept; a model without continuous joints comes back as it is. ValueError
    naming the joints when a joint is not 1-DoF (free-flyer, spherical, planar: ``where`` is
    the message's subject) or there is none.
    """
    several = [model.names[i] for i in range(1, model.njoints) if model.joints[i].nv != 1]
    if several or model.njoints < 2:
        raise ValueError(f'{where} must be a chain of revolute, continuous or prismatic joints'
                         + (f'; {", ".join(several)} are not 1-DoF' if several else ''))
    if model.nq == model.nv:
        return model
    out = pin.Model()
    out.name = model.name
    lower, upper = [], []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        rows = slice(joint.idx_q, joint.idx_q + joint.nq)
        if kind in _UNBOUNDED:
            revolute = _UNBOUNDED[kind]()
        elif kind == 'JointModelRevoluteUnboundedUnaligned':
            data = joint.createData()       # the axis: the motion subspace's angular part
            joint.calc(data, np.array([1.0, 0.0]))
            revolute = pin.JointModelRevoluteUnaligned(np.array(data.S).reshape(-1)[3:])
        elif joint.nq == 1:
            revolute = None
        else:
            raise ValueError(f'{where}: joint {model.names[i]} ({kind}) is neither revolute, '
                             'continuous nor prismatic')
        index = out.addJoint(int(model.parents[i]), joint if revolute is None else revolute,
                             model.jointPlacements[i], model.names[i])
        out.appendBodyToJoint(index, model.inertias[i], pin.SE3.Identity())
        lower.append(model.lowerPositionLimit[rows] if revolute is None else [-math.inf])
        upper.append(model.upperPositionLimit[rows] if revolute is None else [math.inf])
    for frame in model.frames[1:]:            # the same order: the same indices and parents
        out.addFrame(pin.Frame(frame), False)
    out.lowerPositionLimit = np.concatenate(lower)
    out.upperPositionLimit = np.concatenate(upper)
    for name in _VELOCITY_VECTORS:          # nv long: the same for both joints
        if hasattr(model, name):
            setattr(out, name, np.array(getattr(model, name)))
    out.gravity = model.gravity
    return out


def continuous_joints(model: pin.Model) -> np.ndarray:
    """Return whether each joint (J,) is revolute without position limits (continuous)."""
    return np.array([model.joints[i].shortname() in _REVOLUTE
                     and not np.isfinite(model.lowerPositionLimit[model.joints[i].idx_q])
                     and not np.isfinite(model.upperPositionLimit[model.joints[i].idx_q])
                     for i in range(1, model.njoints)], dtype=bool)


def unwrap_angles(log: JointLog, model: pin.Model) -> JointLog:
    """
    Return the log with the continuous joints' angles unwrapped (joint order of the model).

    A continuous joint's driver may wrap its angle to (-pi, pi]: a step of 2 pi there would be
    a spike in every derivative. np.unwrap removes steps over pi between samples, which no
    sampled motion takes; the other joints are as logged.
    """
    continuous = continuous_joints(model)
    if not continuous.any():
        return log
    position = log.position.copy()
    position[:, continuous] = np.unwrap(position[:, continuous], axis=0)
    return dataclasses.replace(log, position=position)


def link_names(model: pin.Model) -> tuple[str, ...]:
    """Return the name of the body each joint moves (its first body frame), joint order."""
    names = []
    for joint in range(1, model.njoints):
        bodies = [f.name for f in model.frames
                  if f.parentJoint == joint and f.type == pin.FrameType.BODY]
        names.append(bodies[0] if bodies else link_name(model.names[joint]))
    return tuple(names)


def standard_names(model: pin.Model) -> tuple[str, ...]:
    """Return the 13 J standard parameter names: ``<link>.<p>`` per link, ``<joint>.<p>``."""
    joints = tuple(model.names[1:])
    return tuple([f'{link}.{p}' for link in link_names(model) for p in LINK_PARAMETERS]
                 + [f'{j}.{p}' for p in JOINT_PARAMETERS for j in joints])


def model_parameters(model: pin.Model) -> np.ndarray:
    """Return the standard parameters (13 J,) a Pinocchio model carries (its inertias etc.)."""
    links = [model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)]
    return np.concatenate(links + [np.array(model.armature), np.array(model.damping),
                                   np.array(model.friction)])


def standard_parameters(inertials: ArmInertials) -> np.ndarray:
    """Return theta (13 J,) of the inertials, in :func:`standard_names` order."""
    links = [pin.Inertia(m, np.array(c), inertials.inertia_matrix(i)).toDynamicParameters()
             for i, (m, c) in enumerate(zip(inertials.mass, inertials.com))]
    return np.concatenate(links + [np.array(inertials.armature), np.array(inertials.damping),
                                   np.array(inertials.friction)])


def link_inertials(theta: np.ndarray, joints: int) -> list[tuple[float, tuple, tuple]]:
    """
    Return (mass, COM, inertia about the COM) per link of standard parameters theta (13 J,).

    mass [kg], COM (3,) [m] in the link frame, inertia (ixx, ixy, ixz, iyy, iyz, izz) [kg m^2].
    """
    out = []
    for i in range(joints):
        link = pin.Inertia.FromDynamicParameters(np.asarray(theta[10 * i:10 * i + 10], float))
        matrix = link.inertia
        out.append((float(link.mass), tuple(float(v) for v in link.lever),
                    (matrix[0, 0], matrix[0, 1], matrix[0, 2], matrix[1, 1], matrix[1, 2],
                     matrix[2, 2])))
    return out


class Regressor:
    """
    The full regressor Y (J, n) of a Pinocchio model and its drives, per sample.

    Columns (:attr:`names`): the links' 10 J; per actuator its rotor inertia (unless
    ``armature=False``), viscous and Coulomb friction through the transmission, R^T (I_a R qdd
    + F_v R qd + F_s sign(R qd)); the joints' own viscous and Coulomb friction where an
    actuator does not drive the joint alone (there they are the actuator's); with ``bias``, a
    constant torque per joint. Without a transmission R = 1 and the actuators are the joints
    (today's ``<joint>.armature`` etc.); with one, ``<actuator>.armature`` etc., in the
    actuator's own units (rotor inertia [kg m^2] at the motor). A model with continuous joints
    is taken as :func:`revolute_model` gives it (:attr:`model`).
    """

    def __init__(self, model: pin.Model, transmission: Optional[Transmission] = None, *,
                 bias: bool = False, armature: bool = True,
                 friction_velocity: float = 0.0) -> None:
        model = revolute_model(model)
        self.model = model
        self.data = model.createData()
        self.joint_names = tuple(model.names[1:])
        joints = len(self.joint_names)
        self.transmission = (None if transmission is None
                             else complete(transmission, self.joint_names))
        if self.transmission is None:
            self.reduction, self.actuators = np.eye(joints), self.joint_names
        else:
            self.reduction = self.transmission.reduction
            self.actuators = self.transmission.actuators
        alone = [np.count_nonzero(row) == 1 for row in self.reduction]
        self.own = np.array([j for j in range(joints) if not any(
            a and self.reduction[k, j] != 0 for k, a in enumerate(alone))], dtype=int)
        self.bias, self.armature = bool(bias), bool(armature)
        # [rad/s] > 0: Coulomb friction as tanh(v / friction_velocity), a smooth reversal
        self.friction_velocity = float(friction_velocity)
        kinds = JOINT_PARAMETERS if self.armature else JOINT_PARAMETERS[1:]
        self.names = tuple(
            [f'{link}.{p}' for link in link_names(model) for p in LINK_PARAMETERS]
            + [f'{a}.{p}' for p in kinds for a in self.actuators]
            + [f'{self.joint_names[j]}.{p}' for p in OWN_FRICTION for j in self.own]
            + ([f'{j}.{BIAS}' for j in self.joint_names] if self.bias else []))
        # actuator velocity in joint units (R_a qd / max|R_a|) below SIGN_VELOCITY: slow
        self._scale = np.max(np.abs(self.reduction), axis=1)

    def signs(self, velocity: np.ndarray) -> np.ndarray:
        """Return each Coulomb column's sign (N, A + own) of joint velocities (N, J) [rad/s]."""
        velocity = np.atleast_2d(velocity)
        actuator = velocity @ self.reduction.T / self._scale      # joint units
        own = velocity[:, self.own]
        if self.friction_velocity > 0.0:
            return np.tanh(np.hstack((actuator, own)) / self.friction_velocity)
        return np.hstack((np.sign(actuator), np.sign(own)))

    def slow(self, velocity: np.ndarray) -> np.ndarray:
        """
        (N, J) whether a joint's equation has a Coulomb term of unknown sign at each sample.

        Its own velocity, or that of an actuator driving it, slower than SIGN_VELOCITY
        (actuator velocities over the largest reduction of their row: in joint units).
        """
        velocity = np.atleast_2d(velocity)
        slow_actuator = np.abs(velocity @ self.reduction.T) / self._scale < SIGN_VELOCITY
        out = np.abs(velocity) < SIGN_VELOCITY
        return out | ((slow_actuator.astype(float) @ (self.reduction != 0)) > 0)

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 sign: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return Y (N, J, n) at N states (each (N, J)).

        ``sign`` (N, A + own) are the Coulomb columns (:meth:`signs` of qd unless given: a
        smoothed sign).
        """
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        count, joints = q.shape
        out = np.zeros((count, joints, len(self.names)))
        links = 10 * joints
        for k in range(count):
            out[k, :, :links] = pin.computeJointTorqueRegressor(
                self.model, self.data, q[k], qd[k], qdd[k])
        sign = self.signs(qd) if sign is None else np.atleast_2d(sign)
        reduction, actuators = self.reduction, len(self.actuators)
        column = links
        terms = ([qdd] if self.armature else []) + [qd]
        for motion in terms:        # R^T diag(R x): joint row j, actuator column a
            out[:, :, column:column + actuators] = (
                reduction.T[None] * (motion @ reduction.T)[:, None, :])
            column += actuators
        out[:, :, column:column + actuators] = reduction.T[None] * sign[:, None, :actuators]
        column += actuators
        own = len(self.own)
        rows = self.own
        out[:, rows, column + np.arange(own)] = qd[:, rows]
        column += own
        out[:, rows, column + np.arange(own)] = sign[:, actuators:]
        column += own
        if self.bias:
            out[:, np.arange(joints), column + np.arange(joints)] = 1.0
        return out

    def settings(self) -> dict:
        """Return the regressor's choices, as a fit's settings record them."""
        return {'bias': self.bias, 'armature': self.armature,
                'friction_velocity': self.friction_velocity}


@dataclasses.dataclass(frozen=True)
class BaseParameters:
    """
    The identifiable combinations of the standard parameters.

    ``independent`` (r,) and ``dependent`` (n - r,) index :attr:`names`; base = theta[independent]
    + beta @ theta[dependent], beta (r, n - r); Y_base = Y[..., independent].
    """

    names: tuple[str, ...]
    independent: np.ndarray
    dependent: np.ndarray
    beta: np.ndarray

    @property
    def count(self) -> int:
        """Return the number of base parameters r."""
        return len(self.independent)

    def project(self, theta: np.ndarray) -> np.ndarray:
        """Return the base parameters (r,) of standard parameters theta (n,)."""
        theta = np.asarray(theta, dtype=float)
        return theta[self.independent] + self.beta @ theta[self.dependent]

    def matrix(self) -> np.ndarray:
        """Return K (r, n), base = K theta."""
        out = np.zeros((self.count, len(self.names)))
        out[np.arange(self.count), self.independent] = 1.0
        out[:, self.dependent] = self.beta
        return out

    def describe(self) -> list[str]:
        """Return each base parameter as its combination, e.g. ``elbow_link.mx + 0.25 ...``."""
        out = []
        for k, column in enumerate(self.independent):
            terms = [self.names[column]]
            for d, value in zip(self.dependent, self.beta[k]):
                if abs(value) > BETA_ZERO:
                    terms.append(f'{"-" if value < 0 else "+"} {abs(value):.6g} {self.names[d]}')
            out.append(' '.join([terms[0]] + terms[1:]))
        return out


def base_parameters(regressor: Regressor, seed: int = BASE_SEED,
                    samples: int = BASE_SAMPLES) -> BaseParameters:
    """
    Find the base parameters of the arm's kinematics from random states (deterministic).

    States uniform within the position limits (at most +-pi), velocities up to 1 rad/s,
    accelerations up to 10 rad/s^2: any generic motion gives the same structure, which is the
    kinematics', not the data's.
    """
    import scipy.linalg     # here: a third of a second that sysid_node's start-up need not pay

    model = regressor.model
    rng = np.random.default_rng(seed)
    shape = (samples, model.nv)
    lower = np.maximum(model.lowerPositionLimit, -math.pi)
    upper = np.minimum(model.upperPositionLimit, math.pi)
    q = rng.uniform(lower, upper, shape)
    qd = rng.uniform(-1.0, 1.0, shape)
    qdd = rng.uniform(-10.0, 10.0, shape)
    stacked = regressor(q, qd, qdd).reshape(-1, len(regressor.names))
    _, r, order = scipy.linalg.qr(stacked, mode='economic', pivoting=True)
    diagonal = np.abs(np.diag(r))
    rank = int(np.sum(diagonal > RANK_TOLERANCE * diagonal[0]))
    independent, dependent = np.sort(order[:rank]), order[rank:]
    dependent = np.sort(dependent)
    # beta: Y_dependent = Y_independent beta exactly (within rounding) on the stacked states.
    beta, *_ = np.linalg.lstsq(stacked[:, independent], stacked[:, dependent], rcond=None)
    beta[np.abs(beta) < BETA_ZERO] = 0.0
    return BaseParameters(regressor.names, independent, dependent, beta)


# ---------------------------------------------------------------------------------------------
# The filtered equation, chunk by chunk
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass
class _Chunk:
    """
    Window centres of one segment: times (n,), Y_base (n, J, r), tau (n, J), segment id.

    known (n, J): whether the joint's Coulomb friction is known over the whole window (no sample
    slower than SIGN_VELOCITY, where friction is anything up to Fc: stiction).
    """

    times: np.ndarray
    y: np.ndarray
    tau: np.ndarray
    segment: int
    known: np.ndarray


def fit_velocity(times: np.ndarray, position: np.ndarray, rows: slice, seg: Segment,
                 order: int) -> np.ndarray:
    """
    Return the fit's own velocity (n, J) [rad/s] at the rows ``rows`` of segment ``seg``.

    The Savitzky-Golay derivative of the position (the segment's window, on the true times
    where the steps are uneven), taken over the rows with up to half a window of the segment
    on either side, so that a chunk's estimates are the whole segment's: centred where the
    window fits, one-sided only at the segment's ends. Coulomb friction's sign follows it, not a
    logged velocity, whose noise flips the sign wherever a joint reverses.
    """
    lo = max(seg.rows.start, rows.start - seg.half)
    hi = min(seg.rows.stop, rows.stop + seg.half)
    velocity, = segment_states(times[lo:hi], position[lo:hi], seg.half, order, (1,))
    return velocity[rows.start - lo:rows.stop - lo]


def _states(position: np.ndarray, velocity: np.ndarray, effort: Optional[np.ndarray],
            seg: Segment, smoother: np.ndarray, regressor: Regressor):
    """
    Return the filtered states, signs, torque and known rows at the segment's window centres.

    ``velocity`` (n, J) is :func:`fit_velocity` at the rows, for the Coulomb signs. q, qd,
    qdd, S[signs], S[tau], known: each (n, J), signs (n, A + own), the regressor's Coulomb
    columns.
    """
    sign = regressor.signs(velocity)
    slow = regressor.slow(velocity).astype(float)

    def apply(x: np.ndarray, weights: np.ndarray) -> np.ndarray:
        return np.column_stack([filter_decimate(np.ascontiguousarray(c), weights, seg.step)
                                for c in x.T])
    q = apply(position, smoother)
    qd = apply(position, seg.first)
    qdd = apply(position, seg.second)
    known = apply(slow, np.ones(len(smoother))) < 0.5
    return (q, qd, qdd, apply(sign, smoother),
            None if effort is None else apply(effort, smoother), known)


def _states_on_times(times: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                     effort: np.ndarray, seg: Segment, order: int, regressor: Regressor):
    """:func:`_states` of an uneven stretch: the same windows (rows), on the true times."""
    slow = regressor.slow(velocity).astype(float)
    q, qd, qdd, (sign, tau) = centre_states(times, position, [regressor.signs(velocity), effort],
                                            seg.half, seg.step, order)
    width = 2 * seg.half + 1
    total = np.vstack((np.zeros((1, slow.shape[1])), np.cumsum(slow, axis=0)))
    starts = seg.step * np.arange(len(q))
    known = (total[starts + width] - total[starts]) < 0.5
    return q, qd, qdd, sign, tau, known


def _chunks(log: JointLog, segments: list[Segment], regressor: Regressor, base: BaseParameters,
            order: int, cache: Optional[dict] = None) -> Iterator[_Chunk]:
    """
    Yield the filtered equation of every segment in chunks of CHUNK_CENTRES centres.

    ``cache``: a dict that one fit's passes share. It keeps the chunks of the latest pass
    (while they total at most CACHE_BYTES), and the next pass on the same log, segments and
    friction velocity takes them from there instead of evaluating the regressor again.
    """
    if (cache is not None and cache.get('log') is log and cache.get('segments') is segments
            and cache.get('friction_velocity') == regressor.friction_velocity):
        yield from cache['chunks']
        return
    kept: Optional[list] = [] if cache is not None else None
    size = 0
    for chunk in _compute_chunks(log, segments, regressor, base, order):
        yield chunk
        if kept is not None:
            kept.append(chunk)
            size += chunk.y.nbytes
            kept = kept if size <= CACHE_BYTES else None
    if kept is not None:
        cache.update(log=log, segments=segments, friction_velocity=regressor.friction_velocity,
                     chunks=kept)


def _compute_chunks(log: JointLog, segments: list[Segment], regressor: Regressor,
                    base: BaseParameters, order: int) -> Iterator[_Chunk]:
    """Compute :func:`_chunks`'s chunks."""
    for number, seg in enumerate(segments):
        smoother = savgol_kernel(seg.half, order, 0, seg.dt)
        width = 2 * seg.half + 1
        start, stop = seg.rows.start, seg.rows.stop
        span = CHUNK_CENTRES * seg.step
        while start + width <= stop:
            end = min(stop, start + span + width - 1)
            rows = slice(start, end)
            velocity = fit_velocity(log.times, log.position, rows, seg, order)
            if is_uniform(log.times[rows]):
                q, qd, qdd, sign, tau, known = _states(
                    log.position[rows], velocity, log.effort[rows], seg, smoother, regressor)
            else:           # jitter or holes: the same windows on the true times
                q, qd, qdd, sign, tau, known = _states_on_times(
                    log.times[rows], log.position[rows], velocity, log.effort[rows], seg,
                    order, regressor)
            centres = start + seg.half + seg.step * np.arange(len(q))
            y = regressor(q, qd, qdd, sign)[:, :, base.independent]
            yield _Chunk(log.times[centres], y, tau, number, known)
            start += len(q) * seg.step


def _segments(log: JointLog, window: float, order: int, gap_factor: float,
              warnings: list) -> list[Segment]:
    segments, dropped = [], 0
    pieces = split_segments(log.times, gap_factor)
    for rows in pieces:
        segment = make_segment(log.times[rows], rows, window, order)
        if segment is None:
            dropped += rows.stop - rows.start
        else:
            segments.append(segment)
    if not segments:
        raise LogError(f'too few samples to differentiate: no stretch between gaps holds a '
                       f'{window} s window and {MIN_DEGREES_OF_FREEDOM} more samples')
    if dropped:
        warnings.append(f'{dropped} samples in stretches shorter than the differentiator '
                        'window were not used')
    if len(pieces) > 1:
        warnings.append(f'{len(pieces) - 1} gap(s) in the stream: fitted {len(segments)} '
                        'segment(s), not differentiated across')
    return segments


# ---------------------------------------------------------------------------------------------
# The fit
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RigidBodyFit:
    """
    Base parameters of the arm and what they explain (``to_dict()`` is the CLI's JSON).

    values, stderr (r,) in base.describe() order [SI]; covariance (r, r); condition: of the
    unit-scaled weighted regressor; rmse [N m], r2 and sigma [N m] (the residual scale the
    weights use) per joint, of the filtered torque; samples: log samples the fit drew on.
    ``standard`` (13 J,) when the fit was constrained to physical links (consistent=True).
    """

    joint_names: tuple[str, ...]
    base: BaseParameters
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    condition: float
    rmse: np.ndarray
    r2: np.ndarray
    sigma: np.ndarray
    samples: int
    settings: dict
    warnings: tuple[str, ...] = ()
    standard: Optional[np.ndarray] = None
    transmission: Optional[Transmission] = None

    method = 'wls'
    model = MODEL_NAME

    def to_dict(self) -> dict:
        """Return the fit as plain JSON types (non-finite numbers as None)."""
        return {
            'model': MODEL_NAME, 'method': self.method, 'joint_names': list(self.joint_names),
            'consistent': self.standard is not None,
            'base_parameters': [
                {'name': f'base_{k}', 'combines': text, 'value': finite_or_none(v),
                 'stderr': finite_or_none(s),
                 'ci95': [finite_or_none(v - Z95 * s), finite_or_none(v + Z95 * s)]}
                for k, (text, v, s) in enumerate(zip(self.base.describe(), self.values,
                                                     self.stderr))],
            'joints': [{'joint': j, 'rmse': finite_or_none(e), 'r2': finite_or_none(r),
                        'sigma': finite_or_none(s)}
                       for j, e, r, s in zip(self.joint_names, self.rmse, self.r2, self.sigma)],
            'condition': finite_or_none(self.condition), 'samples': self.samples,
            'settings': dict(self.settings), 'warnings': list(self.warnings),
            'standard_parameters': None if self.standard is None else dict(
                zip(self.base.names, (float(v) for v in self.standard))),
            'drives': {'bias': bool(self.settings.get('bias', False)),
                       'armature': bool(self.settings.get('armature', True)),
                       'transmission': (None if self.transmission is None
                                        else self.transmission.to_dict()),
                       'terms': drive_report(self)},
        }

    def reduction(self) -> tuple[tuple[str, ...], np.ndarray]:
        """Return the actuators' names and R (A, J) of the fit (1:1 without a transmission)."""
        if self.transmission is None:
            return self.joint_names, np.eye(len(self.joint_names))
        return self.transmission.actuators, self.transmission.reduction


def joint_side_drives(fit: 'RigidBodyFit', theta: np.ndarray) -> tuple[np.ndarray, ...]:
    """
    Return each joint's armature, viscous and Coulomb friction (J,) as a URDF holds them.

    Armature [kg m^2], viscous [N m s/rad] and Coulomb friction [N m] of standard parameters
    theta (the fit's names).

    The drives seen on each joint alone: sum_a R_aj^2 I_a, sum_a R_aj^2 F_v, sum_a |R_aj| F_s
    plus the joint's own friction; a coupled actuator's cross terms (R_aj R_ak, j != k) have no
    place in a URDF and are left out.
    """
    names = list(fit.base.names)
    actuators, reduction = fit.reduction()

    def values(kind: str, owners) -> np.ndarray:
        return np.array([theta[names.index(f'{o}.{kind}')] if f'{o}.{kind}' in names else 0.0
                         for o in owners])
    squares = reduction ** 2
    armature = values('armature', actuators) @ squares
    damping = values('damping', actuators) @ squares + values('own_damping', fit.joint_names)
    friction = (values('friction', actuators) @ np.abs(reduction)
                + values('own_friction', fit.joint_names))
    return armature, damping, friction


def drive_report(fit: 'RigidBodyFit') -> list[dict]:
    """
    Return the drive terms a fit identified apart, each with its 95 % interval.

    Rotor inertias (actuator side, with the value each joint sees, R_aj^2 I_a, beside it),
    frictions and torque biases, each a base parameter of
    its own column with its 95 % interval; ``combines`` says when other columns share it.
    """
    actuators, reduction = fit.reduction()
    leading = {fit.base.names[c]: k for k, c in enumerate(fit.base.independent)}
    texts = fit.base.describe()
    out = []
    for name, k in leading.items():
        owner, _, kind = name.rpartition('.')
        if kind not in JOINT_PARAMETERS + OWN_FRICTION + (BIAS,):
            continue
        value, stderr = float(fit.values[k]), float(fit.stderr[k])
        entry = {'name': name, 'value': finite_or_none(value), 'stderr': finite_or_none(stderr),
                 'ci95': [finite_or_none(value - Z95 * stderr),
                          finite_or_none(value + Z95 * stderr)],
                 'alone': texts[k] == name, 'combines': texts[k]}
        if kind == 'armature' and owner in actuators:
            row = reduction[actuators.index(owner)]
            entry['side'] = 'actuator'
            entry['reflected'] = {j: finite_or_none(r * r * value)
                                  for j, r in zip(fit.joint_names, row) if r}
        out.append(entry)
    return out


# Drive terms that physics keeps non-negative, with their units.
NON_NEGATIVE_DRIVES = {'armature': 'kg m^2', 'damping': 'N m s/rad', 'friction': 'N m',
                       'own_damping': 'N m s/rad', 'own_friction': 'N m'}


def implausible_drives(fit: 'RigidBodyFit') -> dict[tuple[str, str], str]:
    """
    Return {(owner, term): warning} for each drive term identified alone that is negative.

    A rotor inertia or a friction below zero is outside physics: each warning names the
    joint (or actuator), the term and the value. Terms that share a base parameter with
    link inertials are left out: their sum, not the term, is what the data fix.
    """
    found = {}
    for entry in drive_report(fit):
        owner, _, kind = entry['name'].rpartition('.')
        value = entry['value']
        if entry['alone'] and kind in NON_NEGATIVE_DRIVES and value is not None and value < 0:
            found[owner, kind] = (
                f'{owner} {kind} {value:.3g} {NON_NEGATIVE_DRIVES[kind]} is negative, outside '
                f'physics (stderr {entry["stderr"]:.2g}): more excitation needed')
    return found


def fit_rigid_body(log: JointLog, model: Optional[pin.Model] = None, *,
                   window: Optional[float] = None, order: int = SG_ORDER,
                   gap_factor: float = HOLE_GAP_FACTOR, robust: bool = False,
                   consistent: bool = False, transmission: Optional[Transmission] = None,
                   bias: bool = True, armature: bool = True,
                   friction_velocity: Optional[float] = None,
                   progress: Optional[Callable[[float], None]] = None) -> RigidBodyFit:
    """
    Fit the whole arm's base parameters to a log of every joint (module docstring).

    ``model``: the kinematics (:func:`arm_model` of the packaged arm by default, or
    :func:`urdf_model`; continuous joints as :func:`revolute_model` makes them, their logged
    angle unwrapped); its inertials are the prior of the consistent fit only. The log must
    hold every joint of the model, in any order (LogError naming them otherwise). Dropped
    samples are not filled: the differentiator works on the true times. consistent=True
    constrains every link to be physical (:mod:`~arm_kinematics.identification.consistent`).
    ``transmission``: how actuators drive the joints (:class:`Regressor`; None: each joint
    its own 1:1 drive); ``bias``: fit a constant torque per joint; ``armature=False``: no
    rotor inertia (a link-side torque sensor does not see it); ``window`` [s]: the
    differentiator's, None chosen from the data (:func:`choose_window`);
    ``friction_velocity`` [rad/s]:
    the Coulomb model's tanh(v / friction_velocity), 0 a sharp sign, None chosen from the
    data (:func:`_friction_velocity`). TransmissionError when the
    transmission names a joint the model does not have; LogError when the log cannot support
    the fit (a joint missing, too short, too few samples for the parameters).
    """
    model = model or arm_model()
    regressor = Regressor(model, transmission, bias=bias, armature=armature)
    names = regressor.joint_names
    missing = [n for n in names if n not in log.joint_names]
    if missing:
        driven = [f'{n} (driven by '
                  f'{", ".join(a for a, r in zip(regressor.actuators, column) if r)})'
                  for n, column in zip(names, regressor.reduction.T) if n in missing]
        raise LogError(f'the rigid-body model needs every joint of the arm ({", ".join(names)}); '
                       f'the log has no {", ".join(driven)}')
    log = unwrap_angles(log if log.joint_names == names else log.select(names), regressor.model)
    warnings: list[str] = []
    if window is None:
        window = choose_window(log, model, order=order, gap_factor=gap_factor,
                               transmission=transmission, bias=bias, armature=armature,
                               warnings=warnings)
    segments = _segments(log, window, order, gap_factor, warnings)
    base = base_parameters(regressor)
    total = sum(len(range(s.rows.start + s.half, s.rows.stop - s.half, s.step))
                for s in segments)
    if total * len(names) < base.count + MIN_DEGREES_OF_FREEDOM:
        raise LogError(f'{total} window centres cannot fit {base.count} base parameters')
    passes = (3 + (HUBER_ITERATIONS if robust else 0)
              + (len(FRICTION_VELOCITIES) if friction_velocity is None else 0))
    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress:
            progress(min(1.0, done[0] / passes))

    # Pass 1: ordinary least squares, for each joint's residual scale.
    ones = np.ones(len(names))
    cache: dict = {}            # the passes' shared chunks (see _chunks)
    theta, _ = _solve(log, segments, regressor, base, order, ones, cache=cache)
    tick()
    sigma = _residual_scale(log, segments, regressor, base, order, theta, cache)
    tick()
    weights = 1.0 / np.maximum(sigma, np.finfo(float).tiny) ** 2
    if friction_velocity is None:
        regressor.friction_velocity = _friction_velocity(log, segments, regressor, base, order,
                                                         weights, warnings, cache)
    else:
        regressor.friction_velocity = float(friction_velocity)
    theta, normal = _solve(log, segments, regressor, base, order, weights, cache=cache)
    if robust:      # Huber on the raw samples: outliers clipped before the filter spreads them
        raw = log
        for _ in range(HUBER_ITERATIONS):
            log, clipped = _clip_outliers(raw, regressor, base, theta, window, order,
                                          gap_factor)
            new, normal = _solve(log, segments, regressor, base, order, weights, cache=cache)
            stderr = np.sqrt(np.maximum(np.diag(np.linalg.pinv(normal)), 0.0))
            moved = np.max(np.abs(new - theta) / np.maximum(stderr, np.finfo(float).tiny))
            theta = new
            tick()
            if moved < HUBER_TOLERANCE:
                break
        warnings.append(f'robust: {clipped} raw torque samples beyond {HUBER_K} robust scales '
                        'clipped (Huber)')
    covariance, rmse, r2, samples = _covariance(log, segments, regressor, base, order, theta,
                                                weights, normal, cache)
    tick()
    if progress:
        progress(1.0)
    scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
    condition = float(np.sqrt(np.linalg.cond(normal * np.outer(scale, scale))))
    standard = None
    if consistent:
        standard = _consistent(regressor, base, theta, normal, log)
        theta = base.project(standard)
    settings = {'window': window, 'order': order, 'gap_factor': gap_factor, 'robust': robust,
                'segments': len(segments), **regressor.settings()}
    fit = RigidBodyFit(names, base, theta, np.sqrt(np.maximum(np.diag(covariance), 0.0)),
                       covariance, condition, rmse, r2, sigma, samples, settings,
                       tuple(warnings), standard, regressor.transmission)
    return dataclasses.replace(
        fit, warnings=fit.warnings + tuple(implausible_drives(fit).values()))


def _consistent(regressor: Regressor, base: BaseParameters, theta: np.ndarray,
                normal: np.ndarray, log: JointLog) -> np.ndarray:
    """
    Return the consistent fit's standard parameters (:attr:`Regressor.names` order).

    The solver's layout is 13 J then the extras (own friction >= 0, biases free); without
    armature its armature columns are zero (no torque), so the ridge holds them at 0. The
    friction's scale is the joints' effort and velocity limits, or where the model has none
    (a URDF's continuous joint without ``<limit>``) the log's largest torque and speed.
    """
    model, joints = regressor.model, len(regressor.joint_names)
    own, biases = 2 * len(regressor.own), joints if regressor.bias else 0
    layout = list(range(10 * joints))            # solver column of each regressor column
    drives = 3 if regressor.armature else 2
    first = 10 * joints + (0 if regressor.armature else joints)
    layout += list(range(first, first + drives * joints))
    layout += list(range(13 * joints, 13 * joints + own + biases))
    matrix = np.zeros((base.count, 13 * joints + own + biases))
    matrix[:, layout] = base.matrix()
    prior = model_parameters(model)
    if regressor.transmission is not None:       # the model's drives are joint side
        prior[10 * joints:] = 0.0
    prior = np.concatenate((prior, np.zeros(own + biases)))
    effort, velocity = _drive_scales(model, log)
    share = UNIT_SHARE * effort
    units = np.concatenate((share[regressor.own] / velocity[regressor.own], share[regressor.own],
                            share if regressor.bias else np.zeros(0)))
    free = np.concatenate((np.zeros(own, bool), np.ones(biases, bool)))
    solved = consistent_parameters(matrix, theta, normal, prior, effort, velocity, units, free)
    return solved[layout]


def _drive_scales(model: pin.Model, log: JointLog) -> tuple[np.ndarray, np.ndarray]:
    """
    Return each joint's effort [N m] and velocity [rad/s] scale (J,): its limits where finite.

    Where a limit is missing (infinite or not positive) the log's largest |torque|, or its
    speed's SCALE_QUANTILE quantile (a noisy sample's difference is no speed); 1 where the
    log has nothing either.
    """
    limits = [np.asarray(model.effortLimit, float), np.asarray(model.velocityLimit, float)]
    speed = np.abs(np.diff(log.position, axis=0)) / np.diff(log.times)[:, None]
    logged = [np.max(np.abs(log.effort), axis=0), np.quantile(speed, SCALE_QUANTILE, axis=0)]
    return tuple(np.where(np.isfinite(limit) & (limit > 0), limit,
                          np.where(data > 0, data, 1.0)) for limit, data in zip(limits, logged))


def _clip_outliers(log: JointLog, regressor: Regressor, base: BaseParameters,
                   theta: np.ndarray, window: float, order: int,
                   gap_factor: float) -> tuple[JointLog, int]:
    """
    Return the log with each raw torque clipped to the model's +- HUBER_K robust scales.

    The model's torque at every sample (the fit's Savitzky-Golay states) gives raw residuals;
    their scale is each joint's MAD; samples without a prediction stay as they are. Also the
    number of samples clipped.
    """
    q, qd, qdd = log_states(log.times, log.position, None, window, order, gap_factor)
    rows = np.all(np.isfinite(q), axis=1)
    predicted = regressor(q[rows], qd[rows], qdd[rows])[:, :, base.independent] @ theta
    residual = log.effort[rows] - predicted
    scale = MAD_SCALE * np.median(np.abs(residual - np.median(residual, axis=0)), axis=0)
    bound = HUBER_K * np.maximum(scale, np.finfo(float).tiny)
    clipped = np.clip(residual, -bound, bound)
    effort = log.effort.copy()
    effort[rows] = predicted + clipped
    return dataclasses.replace(log, effort=effort), int(np.sum(clipped != residual))


def choose_window(log: JointLog, model: pin.Model, *, order: int = SG_ORDER,
                  gap_factor: float = HOLE_GAP_FACTOR, warnings: Optional[list] = None,
                  **drives) -> float:
    """
    Choose the differentiator's window [s] from the data: held-out prediction of the torque.

    The log is cut into WINDOW_BLOCKS blocks (each at least WINDOW_BLOCK_WINDOWS of the
    largest candidate); each candidate of WINDOW_CANDIDATES is fitted on the even blocks
    (sharp Coulomb sign, one least-squares pass) and predicts the raw torque of the odd ones,
    and back (two folds),
    each joint's error
    variance over its torque variance on the same samples (the blocks' interiors, at most
    WINDOW_SCORE_SAMPLES) for every candidate. The default SG_WINDOW wins unless a smaller window
    predicts more than WINDOW_GAIN better (the geometric mean over the joints of the error
    variance, so that no one joint decides): smoothing that the noise needs is kept, smoothing
    that hides a fast arm's dynamics (a 5 kHz drive moving at 10 Hz and more) is not. A log
    too short to split keeps SG_WINDOW.
    """
    span = log.times[-1] - log.times[0]
    block = max(span / WINDOW_BLOCKS, WINDOW_BLOCK_WINDOWS * max(WINDOW_CANDIDATES))
    which = np.floor((log.times - log.times[0]) / block).astype(int)
    edge = max(WINDOW_CANDIDATES) / 2
    begin = log.times[0] + which * block
    interior = (log.times - begin > edge) & (begin + block - log.times > edge)
    regressor = Regressor(model, **drives)
    base = base_parameters(regressor)
    scores = np.zeros(len(WINDOW_CANDIDATES))
    for fold in (0, 1):                    # even blocks predict odd ones, and back
        test = which % 2 != fold
        train, held = log.rows(~test), log.rows(test)
        inner = test & interior
        rows = np.flatnonzero(inner[test])[::max(1, int(inner.sum() // WINDOW_SCORE_SAMPLES))]
        if len(rows) == 0 or len(train) == 0:
            return SG_WINDOW
        measured = held.effort[rows]
        variance = np.maximum(np.var(measured, axis=0), np.finfo(float).tiny)
        for k, candidate in enumerate(WINDOW_CANDIDATES):  # one least-squares pass each
            try:
                segments = _segments(train, candidate, order, gap_factor, [])
            except LogError:
                scores[k] = math.inf
                continue
            theta, _ = _solve(train, segments, regressor, base, order, np.ones(len(variance)))
            predicted = _predict_rows(regressor, base, theta, held, rows, candidate, order,
                                      gap_factor)
            error = np.nanmean((predicted - measured) ** 2, axis=0)
            scores[k] += float(np.mean(np.log(np.maximum(error / variance,
                                                         np.finfo(float).tiny)))) / 2
    default = WINDOW_CANDIDATES.index(SG_WINDOW)
    best = int(np.argmin(scores))
    gain = math.exp(scores[best] - scores[default]) if math.isfinite(scores[best]) else 1.0
    if gain > 1.0 - WINDOW_GAIN:
        return SG_WINDOW
    if warnings is not None:
        warnings.append(f'differentiator window {WINDOW_CANDIDATES[best]:g} s chosen from the '
                        f'data: held-out torque error variance {gain:.0%} of the '
                        f"{SG_WINDOW:g} s window's (geometric mean over the joints)")
    return float(WINDOW_CANDIDATES[best])


def _predict_rows(regressor: Regressor, base: BaseParameters, theta: np.ndarray,
                  log: JointLog, rows: np.ndarray, window: float, order: int,
                  gap_factor: float) -> np.ndarray:
    """Return predict_log's torque at the rows ``rows`` (increasing indices) only."""
    q, qd, qdd = log_states(log.times, log.position, None, window, order, gap_factor,
                            which=rows)
    q, qd, qdd = q[rows], qd[rows], qdd[rows]
    out = np.full(q.shape, np.nan)
    good = np.all(np.isfinite(q), axis=1)
    out[good] = regressor(q[good], qd[good], qdd[good])[:, :, base.independent] @ theta
    return out


def _friction_velocity(log, segments, regressor, base, order, weights, warnings,
                       cache: Optional[dict] = None) -> float:
    """
    Choose the Coulomb model's reversal velocity [rad/s] from the data (0: a sharp sign).

    Each of FRICTION_VELOCITIES is fitted (weighted least squares, the same windows); the one
    whose weighted residual is least wins, the sharp sign unless a smooth one is more than
    FRICTION_GAIN better: a simulated Coulomb arm keeps its sign, a real drive whose friction
    reverses gradually (pre-sliding, compliance) gets a tanh.
    """
    residuals = []
    for candidate in FRICTION_VELOCITIES:
        regressor.friction_velocity = candidate
        theta, normal, rhs, squares = _solve(log, segments, regressor, base, order, weights,
                                             squares=True, cache=cache)
        residuals.append(squares - 2.0 * rhs @ theta + theta @ normal @ theta)
    best = int(np.argmin(residuals))
    if residuals[best] > (1.0 - FRICTION_GAIN) * residuals[0]:
        return 0.0
    warnings.append(f'Coulomb friction reverses smoothly: tanh(v / '
                    f'{FRICTION_VELOCITIES[best]:g} rad/s), weighted residual '
                    f"{residuals[best] / residuals[0]:.1%} of the sharp sign's")
    return float(FRICTION_VELOCITIES[best])


def _solve(log, segments, regressor, base, order, weights, squares: bool = False,
           cache: Optional[dict] = None):
    """
    Weighted least squares over every chunk: theta (r,), the normal matrix A (r, r).

    With ``squares``: also the right-hand side b (r,) and sum w tau^2 (the residual is
    sum w tau^2 - 2 theta b + theta A theta).
    """
    normal = np.zeros((base.count, base.count))
    rhs = np.zeros(base.count)
    total = 0.0
    for chunk in _chunks(log, segments, regressor, base, order, cache):
        w = weights * chunk.known
        weighted = (chunk.y * w[:, :, None]).reshape(-1, base.count)
        normal += weighted.T @ chunk.y.reshape(-1, base.count)     # one BLAS product
        rhs += weighted.T @ chunk.tau.reshape(-1)
        total += float(np.sum(w * chunk.tau ** 2))
    scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
    scaled = normal * np.outer(scale, scale)
    theta = scale * np.linalg.lstsq(scaled, scale * rhs, rcond=None)[0]
    if squares:
        return theta, normal, rhs, total
    return theta, normal


def _residual_scale(log, segments, regressor, base, order, theta,
                    cache: Optional[dict] = None) -> np.ndarray:
    """Each joint's residual standard deviation (J,) of the filtered equation [N m]."""
    total, count = np.zeros(len(regressor.joint_names)), np.zeros(len(regressor.joint_names))
    for chunk in _chunks(log, segments, regressor, base, order, cache):
        total += np.sum(chunk.known * (chunk.tau - chunk.y @ theta) ** 2, axis=0)
        count += chunk.known.sum(axis=0)
    return np.sqrt(total / np.maximum(count - base.count / len(total), 1.0))


def _covariance(log, segments, regressor, base, order, theta, weights, normal,
                cache: Optional[dict] = None):
    """
    Sandwich covariance A^-1 S A^-1 over the window's lags; rmse, r2 per joint; samples.

    g_i = Y_i^T W r_i per centre; S = sum over pairs of centres of one segment less than a
    window apart of g_i g_k^T (the filter's support: beyond it residuals of white noise are
    uncorrelated).
    """
    joints = len(regressor.joint_names)
    meat = np.zeros((base.count, base.count))
    squares, sums, sums2, count = (np.zeros(joints) for _ in range(4))
    lags = {n: -(-(2 * s.half + 1) // s.step) for n, s in enumerate(segments)}
    tail, tail_segment = None, None
    for chunk in _chunks(log, segments, regressor, base, order, cache):
        residual = chunk.tau - chunk.y @ theta
        w = weights * chunk.known
        g = np.einsum('njr,nj->nr', chunk.y, w * residual)
        if tail is not None and tail_segment == chunk.segment:
            g_all, first = np.vstack((tail, g)), len(tail)
        else:
            g_all, first = g, 0
        lag_count = lags[chunk.segment]
        # earlier[i]: the sum of g over the lag_count - 1 centres before centre i of this
        # chunk (they may reach into the tail): the pairs (i - lag, i) in one product
        earlier = np.zeros_like(g)
        for lag in range(1, lag_count):
            lo = max(first, lag)
            if lo >= len(g_all):
                break
            earlier[lo - first:] += g_all[lo - lag:len(g_all) - lag]
        cross = earlier.T @ g
        meat += g.T @ g + cross + cross.T
        tail, tail_segment = g_all[-lag_count:], chunk.segment
        squares += np.sum(chunk.known * residual ** 2, axis=0)
        sums += np.sum(chunk.known * chunk.tau, axis=0)
        sums2 += np.sum(chunk.known * chunk.tau ** 2, axis=0)
        count += chunk.known.sum(axis=0)
    inverse = np.linalg.pinv(normal)
    covariance = inverse @ meat @ inverse
    count = np.maximum(count, 1.0)
    variance = sums2 / count - (sums / count) ** 2
    samples = sum(s.rows.stop - s.rows.start for s in segments)
    return (covariance, np.sqrt(squares / count),
            1.0 - squares / count / np.maximum(variance, np.finfo(float).tiny), samples)


# ---------------------------------------------------------------------------------------------
# Prediction
# ---------------------------------------------------------------------------------------------

def predict_log(fit: RigidBodyFit, log: JointLog,
                model: Optional[pin.Model] = None) -> np.ndarray:
    """
    Return the predicted joint torques (N, J) [N m] at every sample of the log, joint order.

    q, qd, qdd are the fit's Savitzky-Golay estimates on the log's true times, one-sided at a
    segment's ends (:func:`~arm_kinematics.identification.timing.log_states`), as the fit
    took them: qd is the derivative of the position even when the log has a velocity (its
    noise would flip Coulomb friction's sign at every reversal). NaN only in segments too short
    to differentiate. Coulomb friction takes the sign (or the fit's tanh) of qd at the sample.
    A continuous joint's angle is unwrapped first (:func:`unwrap_angles`).
    """
    settings = fit.settings
    regressor = Regressor(model or arm_model(), fit.transmission,
                          bias=settings.get('bias', False),
                          armature=settings.get('armature', True),
                          friction_velocity=settings.get('friction_velocity', 0.0))
    log = unwrap_angles(log.select(fit.joint_names), regressor.model)
    return _predict_rows(regressor, fit.base, fit.values, log, np.arange(len(log)),
                         settings['window'], settings['order'], settings['gap_factor'])


# ---------------------------------------------------------------------------------------------
# The live fit: normal equations summed as the samples come
# ---------------------------------------------------------------------------------------------

class LiveRigidBodyFit:
    """
    The rigid-body fit of a stream, its normal equations updated with every batch of samples.

    :meth:`add` takes samples in time order (any batch size); each complete window centre
    (the batch fit's grid, at the stream's first median step) adds its rows to per-joint sums
    A_j = sum y y^T, b_j = sum y tau, sum tau^2, so memory and the cost of :meth:`result` do not
    grow with the stream. A step over gap_factor median steps starts a new segment (nothing is
    differentiated across). :meth:`result` solves as the batch fit does (least squares for each
    joint's residual scale, then weighted), with the covariance (sum w_j A_j)^-1 times the
    smoother's variance inflation at the decimation step (exact for white torque noise and
    regressors slow over a window; the batch fit's sandwich makes no such assumption).
    """

    def __init__(self, model: Optional[pin.Model] = None, *, window: float = SG_WINDOW,
                 order: int = SG_ORDER, gap_factor: float = GAP_FACTOR,
                 transmission: Optional[Transmission] = None, bias: bool = True,
                 armature: bool = True) -> None:
        self.regressor = Regressor(model or arm_model(), transmission, bias=bias,
                                   armature=armature)
        self.base = base_parameters(self.regressor)
        self.joint_names = self.regressor.joint_names
        self.window, self.order, self.gap_factor = window, order, gap_factor
        self._cut = min(gap_factor, LIVE_GAP_FACTOR)   # no filling here: a drop is a gap
        joints, count = len(self.joint_names), self.base.count
        self.normal = np.zeros((joints, count, count))
        self.rhs = np.zeros((joints, count))
        self.squares, self.sums, self.rows = (np.zeros(joints) for _ in range(3))
        self.samples = 0
        self._segment: Optional[Segment] = None
        self._smoother: Optional[np.ndarray] = None
        self._pending: list[np.ndarray] = []       # [times, position, effort]
        self._continuous = continuous_joints(self.regressor.model)
        self._last: Optional[np.ndarray] = None    # the last sample's position, unwrapped

    def add(self, times: np.ndarray, position: np.ndarray, effort: np.ndarray,
            velocity: Optional[np.ndarray] = None) -> None:
        """
        Add samples: times [s] (n,), position [rad], effort [N m] (n, J).

        ``velocity`` (n, J) is accepted and not used: as in the batch fit, qd and Coulomb
        friction's sign are the Savitzky-Golay derivative of the position (:func:`fit_velocity`).
        A step over min(gap_factor, LIVE_GAP_FACTOR) median steps inside the batch or before it
        ends the segment there, and the samples after it start a new one: unlike the batch fit,
        the live one does not fill dropped samples, so one dropped message is a gap. A
        continuous joint's angle is unwrapped (:func:`unwrap_angles`), from batch to batch.
        """
        position = self._unwrap(np.atleast_2d(np.asarray(position, float)))
        fields = [np.asarray(times, float), position, np.atleast_2d(np.asarray(effort, float))]
        self.samples += len(fields[0])
        steps = np.diff(fields[0])
        if len(steps) == 0:
            self._add_even(fields)
            return
        dt = self._segment.dt if self._segment is not None else float(np.median(steps))
        cuts = np.flatnonzero(steps > self._cut * dt) + 1
        for piece in np.split(np.arange(len(fields[0])), cuts):
            self._add_even([field[piece] for field in fields])

    def _unwrap(self, position: np.ndarray) -> np.ndarray:
        """Return the batch's positions with continuous joints unwrapped across batches too."""
        if not self._continuous.any() or len(position) == 0:
            return position
        position = position.copy()
        angles = position[:, self._continuous]
        if self._last is not None:
            angles = np.vstack((self._last[self._continuous], angles))
        position[:, self._continuous] = np.unwrap(angles, axis=0)[len(angles) - len(position):]
        self._last = position[-1]
        return position

    def _add_even(self, fields: list[np.ndarray]) -> None:
        """Add samples evenly spaced (no gap among them) to the pending ones, and consume."""
        if self._pending:
            last = self._pending[0][-1]
            if self._segment is not None and (
                    fields[0][0] - last > self._cut * self._segment.dt):
                self._pending = []                 # a gap: a new segment
            else:
                fields = [np.concatenate((old, new)) for old, new in zip(self._pending, fields)]
        self._pending = fields
        self._consume()

    def _consume(self) -> None:
        times = self._pending[0]
        if self._segment is None:
            if len(times) < 2 * MIN_DEGREES_OF_FREEDOM:
                return
            self._segment = make_segment(times, slice(0, len(times)), self.window, self.order)
            if self._segment is None:
                return
            self._smoother = savgol_kernel(self._segment.half, self.order, 0, self._segment.dt)
        seg = self._segment
        width, step = 2 * seg.half + 1, seg.step
        if len(times) < width:
            return
        position, effort = self._pending[1], self._pending[2]
        velocity, = segment_states(times, position, seg.half, self.order, (1,))
        q, qd, qdd, sign, tau, known = _states(position, velocity, effort, seg, self._smoother,
                                               self.regressor)
        y = self.regressor(q, qd, qdd, sign)[:, :, self.base.independent]
        weighted = y * known[:, :, None]
        self.normal += np.einsum('njr,njs->jrs', weighted, y)
        self.rhs += np.einsum('njr,nj->jr', weighted, tau)
        self.squares += np.sum(known * tau ** 2, axis=0)
        self.sums += np.sum(known * tau, axis=0)
        self.rows += known.sum(axis=0)
        keep = len(q) * step                       # the next centre's window starts here
        self._pending = [field[keep:] for field in self._pending]

    def result(self) -> Optional[RigidBodyFit]:
        """Return the fit so far, or None while too few rows (MIN_DEGREES_OF_FREEDOM beyond)."""
        count = self.base.count
        if self.rows.sum() < count + MIN_DEGREES_OF_FREEDOM:
            return None

        def solve(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            normal = np.einsum('j,jrs->rs', weights, self.normal)
            rhs = weights @ self.rhs
            scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
            theta = scale * np.linalg.lstsq(normal * np.outer(scale, scale), scale * rhs,
                                            rcond=None)[0]
            return theta, normal

        def residual(theta: np.ndarray) -> np.ndarray:
            return np.maximum(self.squares - 2.0 * self.rhs @ theta
                              + np.einsum('r,jrs,s->j', theta, self.normal, theta), 0.0)

        self._check_excitation()
        theta, _ = solve(np.ones(len(self.joint_names)))
        dof = np.maximum(self.rows - count / len(self.joint_names), 1.0)
        # A joint the model explains exactly (an arm at rest, noiseless) would weigh infinitely.
        sigma = np.maximum(np.sqrt(residual(theta) / dof), SIGMA_FLOOR)
        weights = 1.0 / sigma ** 2
        theta, normal = solve(weights)
        squares = residual(theta)
        rows = np.maximum(self.rows, 1.0)
        variance = self.squares / rows - (self.sums / rows) ** 2
        inflation = self._inflation()
        covariance = np.linalg.pinv(normal) * inflation * float(
            np.sum(weights * squares) / max(np.sum(self.rows) - count, 1.0))
        scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
        condition = float(np.sqrt(np.linalg.cond(normal * np.outer(scale, scale))))
        settings = {'window': self.window, 'order': self.order, 'gap_factor': self.gap_factor,
                    'robust': False, 'segments': None, 'live': True,
                    **self.regressor.settings()}
        fit = RigidBodyFit(self.joint_names, self.base, theta,
                           np.sqrt(np.maximum(np.diag(covariance), 0.0)), covariance,
                           condition, np.sqrt(squares / rows),
                           1.0 - squares / rows / np.maximum(variance, np.finfo(float).tiny),
                           sigma, self.samples, settings,
                           transmission=self.regressor.transmission)
        return dataclasses.replace(fit, warnings=tuple(implausible_drives(fit).values()))

    def _check_excitation(self) -> None:
        """
        Raise LogError unless the samples so far determine every base parameter.

        An arm that has not moved (or moved one joint a little) leaves the normal equations
        singular: numpy's solution would be arbitrary in the directions the data do not see.
        The message names the base parameter that is least determined.
        """
        normal = self.normal.sum(axis=0)
        scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
        eigenvalues, vectors = np.linalg.eigh(normal * np.outer(scale, scale))
        lacking = int(np.sum(eigenvalues <= eigenvalues[-1] * EXCITATION_TOLERANCE))
        if eigenvalues[-1] > 0.0 and not lacking:
            return
        least = self.base.names[self.base.independent[int(np.argmax(np.abs(vectors[:, 0])))]]
        raise LogError(f'not enough excitation yet: the samples do not determine {lacking} of '
                       f'the {self.base.count} base parameters (the least: {least}); move '
                       'every joint (sysid/run_experiments)')

    def _inflation(self) -> float:
        """Sum over lags of the smoother's autocorrelation at the decimation step, over lag 0."""
        weights, step = self._smoother, self._segment.step
        full = np.correlate(weights, weights, mode='full')[len(weights) - 1:]
        lags = full[::step]
        return float((lags[0] + 2.0 * lags[1:].sum()) / lags[0])
