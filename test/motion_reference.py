"""
Independent references for the motion tests: doc/derivation.md's literal chain, capsule distances.

Nothing here uses the package's kinematics or collision code: the chain is the product of the
derivation's elementary matrices, written out with plain numpy, and the capsule distances are
Ericson's closest points of two segments (Real-Time Collision Detection, 5.1.9).
"""

import numpy as np


def dx(d):
    m = np.eye(4)
    m[0, 3] = d
    return m


def dy(d):
    m = np.eye(4)
    m[1, 3] = d
    return m


def dz(d):
    m = np.eye(4)
    m[2, 3] = d
    return m


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def chain_frames(q, g):
    """
    Frames of doc/derivation.md's chain, each factor a literal matrix.

    T = Dz(l0)Rz(q0) . Ry(q1) . Dx(l1)Ry(q2) . Dy(d1)Dx(l2)Ry(q3) . Dy(d1)Dz(d2)Dx(l3)Rx(q4).
    Returns the poses in base_link of the shoulder, elbow, wrist pitch and tool frames; ``g`` is
    a dict of l0, l1, l2, l3, d1, d2 [m].
    """
    shoulder = dz(g['l0']) @ rz(q[0]) @ ry(q[1])
    elbow = shoulder @ dx(g['l1']) @ ry(q[2])
    wrist = elbow @ dy(g['d1']) @ dx(g['l2']) @ ry(q[3])
    tool = wrist @ dy(g['d1']) @ dz(g['d2']) @ dx(g['l3']) @ rx(q[4])
    return shoulder, elbow, wrist, tool


def tool_point(q, g):
    """Return the tool point (3,) [m] by the literal chain."""
    return chain_frames(q, g)[3][:3, 3]


def arm_segments(q, g):
    """Return {body: (start, end)} [m] in base_link: the column, upper arm, forearm, wrist."""
    shoulder, elbow, wrist, tool = chain_frames(q, g)
    return {
        'base_link': (np.zeros(3), np.array([0.0, 0.0, g['l0']])),
        'shoulder_link': (shoulder[:3, 3], elbow[:3, 3]),
        'elbow_link': (elbow[:3, 3], wrist[:3, 3]),
        'wrist_pitch_link': (wrist[:3, 3], tool[:3, 3]),
    }


def segment_distance(p1, q1, p2, q2):
    """Return the distance [m] between segments p1-q1 and p2-q2 (Ericson 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    eps = 1e-15
    if a <= eps and e <= eps:
        return float(np.linalg.norm(r))
    if a <= eps:
        s, t = 0.0, np.clip(f / e, 0.0, 1.0)
    else:
        c = d1 @ r
        if e <= eps:
            s, t = np.clip(-c / a, 0.0, 1.0), 0.0
        else:
            b = d1 @ d2
            denom = a * e - b * b
            s = np.clip((b * f - c * e) / denom, 0.0, 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = np.clip(-c / a, 0.0, 1.0), 0.0
            elif t > 1.0:
                s, t = np.clip((b - c) / a, 0.0, 1.0), 1.0
    return float(np.linalg.norm((p1 + d1 * s) - (p2 + d2 * t)))


# --- Newton-Euler inverse dynamics, by hand --------------------------------------------------

GRAVITY = 9.81


def _skew_cross(a, b):
    return np.cross(a, b)


def _axis_rotation(axis, angle):
    """Rotation matrix (3, 3) about a coordinate axis 'x', 'y' or 'z'."""
    return {'x': rx, 'y': ry, 'z': rz}[axis](angle)[:3, :3]


def newton_euler(q, qd, qdd, g, links):
    """
    Joint torques [N m] of doc/derivation.md's chain by the recursive Newton-Euler equations.

    ``links``: one dict per joint (chain order) with mass [kg], com (3,) [m] and inertia
    (3, 3) [kg m^2] about the COM in the joint's frame, armature [kg m^2], damping [N m s/rad]
    and coulomb [N m]. Frame i follows joint i: its origin is the translation before the
    rotation (Dz(l0); 0; Dx(l1); Dy(d1)Dx(l2); Dy(d1)Dz(d2)Dx(l3)), its axis z, y, y, y, x.
    Gravity 9.81 m/s^2 along -z of base_link, as a base acceleration of +9.81 along z.
    """
    origins = [np.array([0, 0, g['l0']]), np.zeros(3), np.array([g['l1'], 0, 0]),
               np.array([g['l2'], g['d1'], 0]), np.array([g['l3'], g['d1'], g['d2']])]
    axes = ['z', 'y', 'y', 'y', 'x']
    units = {'x': np.array([1.0, 0, 0]), 'y': np.array([0, 1.0, 0]), 'z': np.array([0, 0, 1.0])}
    omega, alpha, accel = np.zeros(3), np.zeros(3), np.array([0.0, 0.0, GRAVITY])
    rotations, forces, torques_at_com = [], [], []
    state = []
    for i in range(5):
        rotation = _axis_rotation(axes[i], q[i])          # frame i axes in frame i-1
        back = rotation.T
        z = units[axes[i]]
        accel = back @ (accel + _skew_cross(alpha, origins[i])
                        + _skew_cross(omega, _skew_cross(omega, origins[i])))
        omega_parent = back @ omega
        omega = omega_parent + z * qd[i]
        alpha = back @ alpha + _skew_cross(omega_parent, z * qd[i]) + z * qdd[i]
        link = links[i]
        com = np.asarray(link['com'], float)
        accel_com = accel + _skew_cross(alpha, com) + _skew_cross(omega, _skew_cross(omega, com))
        inertia = np.asarray(link['inertia'], float)
        forces.append(link['mass'] * accel_com)
        torques_at_com.append(inertia @ alpha + _skew_cross(omega, inertia @ omega))
        rotations.append(rotation)
        state.append(z)
    tau = np.zeros(5)
    force_child, torque_child = np.zeros(3), np.zeros(3)
    for i in reversed(range(5)):
        com = np.asarray(links[i]['com'], float)
        if i + 1 < 5:
            child_rotation, child_origin = rotations[i + 1], origins[i + 1]
            f_child = child_rotation @ force_child
            n_child = child_rotation @ torque_child + _skew_cross(child_origin, f_child)
        else:
            f_child, n_child = np.zeros(3), np.zeros(3)
        force = forces[i] + f_child
        torque = torques_at_com[i] + _skew_cross(com, forces[i]) + n_child
        tau[i] = (torque @ state[i] + links[i]['armature'] * qdd[i] + links[i]['damping'] * qd[i]
                  + links[i]['coulomb'] * np.sign(qd[i]))
        force_child, torque_child = force, torque
    return tau


def links_from_parameters(params):
    """Return newton_euler's links from config/arm.yaml's flat inertial parameters."""
    links = []
    for i in range(5):
        ixx, ixy, ixz, iyy, iyz, izz = (params[f'inertial.{k}'][i]
                                        for k in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz'))
        links.append({
            'mass': params['inertial.mass'][i],
            'com': [params[f'inertial.com_{a}'][i] for a in 'xyz'],
            'inertia': [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]],
            'armature': params['joint_dynamics.armature'][i],
            'damping': params['joint_dynamics.damping'][i],
            'coulomb': params['joint_dynamics.friction'][i],
        })
    return links
