"""
Picking the arm's joints out of a JointState-like message (plain Python, no ROS).

Joints are matched by name, in any order; names the arm does not have are ignored.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

# Largest JointState accepted: more names than this is refused unread, not processed.
MAX_JOINT_NAMES = 1024


class JointStateError(ValueError):
    """A joint state cannot give the arm's positions; the message names the problem."""


class NonFiniteJointError(JointStateError):
    """A joint value is NaN or infinite."""


def select_positions(names: Sequence[str], values: Sequence[float],
                     joint_names: Sequence[str], field: str = 'position') -> np.ndarray:
    """
    Values (len(joint_names),) of ``joint_names`` from parallel ``names`` / ``values``.

    Raises JointStateError naming the problem: too many names, lengths that differ, a joint
    missing or given twice, a value that is not finite.
    """
    if len(names) > MAX_JOINT_NAMES:
        raise JointStateError(f'{len(names)} joint names is more than the {MAX_JOINT_NAMES} '
                              'accepted')
    if len(values) != len(names):
        raise JointStateError(f'{len(names)} names but {len(values)} {field} values')
    index = {}
    for i, name in enumerate(names):
        if name in index:
            raise JointStateError(f'joint {name!r} is given twice')
        index[name] = i
    missing = [name for name in joint_names if name not in index]
    if missing:
        raise JointStateError(f'missing joint(s) {", ".join(missing)} '
                              f'(got {", ".join(map(str, names)) or "no names"})')
    selected = [float(values[index[name]]) for name in joint_names]
    bad = [name for name, value in zip(joint_names, selected) if not math.isfinite(value)]
    if bad:
        raise NonFiniteJointError(f'{field} of {", ".join(bad)} is not finite')
    return np.array(selected)
