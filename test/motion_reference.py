"""
Independent references for the motion tests: the derivation's literal chain, capsule distances.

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
    Frames of the derivation's chain, each factor a literal matrix.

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
