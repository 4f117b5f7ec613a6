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
# Largest joint value accepted (about 160 000 turns); beyond it sums of angles lose every digit
# and can overflow [rad, rad/s or N m].
MAX_ABS_VALUE = 1e6
# Error messages quote at most this many names, each cut to NAME_QUOTE_CHARS characters.
NAMES_QUOTED = 8
NAME_QUOTE_CHARS = 40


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
            raise JointStateError(f'joint {quote([name])!r} is given twice')
        index[name] = i
    missing = [name for name in joint_names if name not in index]
    if missing:
        raise JointStateError(f'missing joint(s) {quote(missing)} (got {quote(names)})')
    selected = [float(values[index[name]]) for name in joint_names]
    bad = [name for name, value in zip(joint_names, selected) if not math.isfinite(value)]
    if bad:
        raise NonFiniteJointError(f'{field} of {", ".join(bad)} is not finite')
    huge = [name for name, value in zip(joint_names, selected) if abs(value) > MAX_ABS_VALUE]
    if huge:
        raise JointStateError(f'{field} of {", ".join(huge)} is beyond +-{MAX_ABS_VALUE:g}')
    return np.array(selected)


def quote(names: Sequence[str]) -> str:
    """List names for a message: at most NAMES_QUOTED, each cut to NAME_QUOTE_CHARS."""
    if not names:
        return 'no names'
    shown = [str(n) if len(str(n)) <= NAME_QUOTE_CHARS else str(n)[:NAME_QUOTE_CHARS] + '...'
             for n in names[:NAMES_QUOTED]]
    more = len(names) - NAMES_QUOTED
    return ', '.join(shown) + (f' and {more} more' if more > 0 else '')
