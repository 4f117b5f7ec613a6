"""
Physically consistent rigid-body parameters: a semidefinite least-squares fit (cvxpy, no ROS).

Base parameters say what the torques determine, not a body that could exist: an unconstrained
fit may need a negative mass or an inertia breaking the triangle inequality somewhere in the
null space, and a simulator cannot load that. Here the standard parameters theta (13 J) are
fitted with every link constrained to a valid body (Wensing, Kim, Slotine 2017): the pseudo-
inertia

    P = [[tr(I)/2 * 1 - I,  m c], [(m c)^T,  m]] >= eps * 1   (4 x 4, I about the link origin)

is positive definite, which holds exactly when the mass is positive and the inertia about the
centre of mass is positive definite and meets the triangle inequality; armature, viscous and
Coulomb friction are >= 0. The cost is the weighted least squares' own, (K theta - b)^T A (K
theta - b) with b the unconstrained base estimate and A its normal matrix; the directions the
data cannot see are held near the nominal arm by a small ridge (REGULARISATION of the cost's
scale), so the answer is unique. Solver: Clarabel, cvxpy's default conic solver.
"""

from __future__ import annotations

import numpy as np

PSEUDO_INERTIA_FLOOR = 1e-9   # eps [kg m^2]: P - eps 1 must be positive semidefinite
UNIT_SHARE = 0.01             # friction's scale: this share of the effort limit
REGULARISATION = 1e-3         # ridge towards the nominal arm [cost units per (100 %)^2]


class ConsistencyError(ValueError):
    """The semidefinite program found no physically consistent arm (infeasible or failed)."""


def consistent_parameters(matrix: np.ndarray, values: np.ndarray, normal: np.ndarray,
                          prior: np.ndarray, effort: np.ndarray, velocity: np.ndarray,
                          extra_units: np.ndarray = np.zeros(0),
                          extra_free: np.ndarray = np.zeros(0, bool)) -> np.ndarray:
    """
    Return the physical standard parameters theta (13 J + E,) closest to ``values`` in the fit.

    ``matrix`` K (r, 13 J + E) maps standard to base parameters, ``values`` the unconstrained
    base estimate (r,), ``normal`` its normal matrix A (r, r), ``prior`` the nominal arm's
    theta, ``effort`` [N m] and ``velocity`` [rad/s] the joints' limits (J,), the friction's
    scale. The E extra parameters after the 13 J (the joints' own friction, torque biases)
    are measured in ``extra_units`` (E,) and kept >= 0 unless ``extra_free`` (E,) says so.
    ConsistencyError when the solver fails or finds no physical arm.
    """
    import cvxpy as cp

    joints = len(effort)
    extra_units = np.asarray(extra_units, float)
    extra_free = np.asarray(extra_free, bool)
    scale = 1.0 / np.sqrt(np.maximum(np.diag(normal), np.finfo(float).tiny))
    scaled = normal * np.outer(scale, scale)
    root = np.linalg.cholesky(scaled + 1e-12 * np.eye(len(scaled))).T
    # theta in units of its prior's magnitude per link, so that the ridge weighs links alike;
    # the data's cost |M x - c|^2 is the fit's: one unit is about one standard error squared
    unit = np.concatenate((_units(prior[:13 * joints], np.asarray(effort, float),
                                  np.asarray(velocity, float)), extra_units))
    data = root @ (matrix * unit / scale[:, None])
    target = root @ (values / scale)
    theta = cp.Variable(len(prior))
    real = cp.multiply(unit, theta)
    cost = cp.sum_squares(data @ theta - target) + REGULARISATION * cp.sum_squares(
        theta - prior / unit)
    bounded = np.flatnonzero(np.concatenate((np.zeros(10 * joints, bool),
                                             np.ones(3 * joints, bool), ~extra_free)))
    constraints = [real[bounded] >= 0.0]
    for i in range(joints):
        p = real[10 * i:10 * i + 10]
        m, h = p[0], p[1:4]
        ixx, ixy, iyy, ixz, iyz, izz = (p[k] for k in range(4, 10))
        inertia = cp.bmat([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        trace = (ixx + iyy + izz) / 2.0
        second = trace * np.eye(3) - inertia
        pseudo = cp.bmat([[second, cp.reshape(h, (3, 1), order='F')],
                          [cp.reshape(h, (1, 3), order='F'), cp.reshape(m, (1, 1), order='F')]])
        constraints.append(pseudo - PSEUDO_INERTIA_FLOOR * np.eye(4) >> 0)
    problem = cp.Problem(cp.Minimize(cost), constraints)
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as error:
        raise ConsistencyError(f'the consistent fit failed: {error}') from error
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or theta.value is None:
        raise ConsistencyError(f'the consistent fit found no physical arm ({problem.status})')
    return unit * theta.value


def _units(prior: np.ndarray, effort: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """
    Return a magnitude (> 0) per standard parameter, the unit the ridge measures it in.

    Of its kind in its link of the prior; for the joints' friction, at least UNIT_SHARE of the
    effort limit (over the velocity limit for B).
    """
    joints = len(effort)
    unit = np.empty_like(prior)
    for i in range(joints):
        link = np.abs(prior[10 * i:10 * i + 10])
        unit[10 * i] = link[0]
        unit[10 * i + 1:10 * i + 4] = max(link[1:4].max(), 1e-3 * link[0])
        unit[10 * i + 4:10 * i + 10] = max(link[4:10].max(), 1e-6 * link[0])
    armature, damping, friction = np.abs(prior[10 * joints:]).reshape(3, joints)
    inertia = unit[[10 * i + 4 for i in range(joints)]]
    unit[10 * joints:] = np.concatenate((
        np.maximum(armature, inertia), np.maximum(damping, UNIT_SHARE * effort / velocity),
        np.maximum(friction, UNIT_SHARE * effort)))
    return unit
