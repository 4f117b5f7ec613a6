"""
The mock arm's true dynamics as text: each plant's parameters and the controller (no ROS).

What ``arm-kinematics mock-params`` prints; each plant writes its own section
(:meth:`~arm_kinematics.dynamics.plants.PlantKind.report`).
"""

from __future__ import annotations

from typing import Any, Optional

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.inertials import ArmInertials
from arm_kinematics.dynamics.per_joint import ArmDynamics
from arm_kinematics.dynamics.plants import PLANTS
from arm_kinematics.dynamics.simulation import (
    computed_torque_gains, NATURAL_FREQUENCY_RAD_S, PER_JOINT)


def format_ground_truth(dynamics: ArmDynamics, arm: ArmConfig,
                        natural_frequency: float = NATURAL_FREQUENCY_RAD_S,
                        inertials: Optional[ArmInertials] = None,
                        model: Optional[str] = None, **truths: Any) -> str:
    """
    Return a text report of the true dynamics: the plant, its parameters and the controller.

    Each plant's report whose truth is given (``dynamics``: the per-joint table of I, B, gc,
    gs, Fc; ``inertials``: the rigid body's table with, at doc/derivation.md's hold pose, every
    joint's holding torque, damping and effective inertia M_ii + armature; another plant's by
    its keyword in ``truths``). ``model`` (the plant in use) comes first, the others marked as
    not in use; without it, the per-joint table first.
    """
    kp, kd = computed_torque_gains(natural_frequency)
    given = {'dynamics': dynamics, 'inertials': inertials, **truths}
    sections = {kind.name: kind.report(arm, given[kind.truth]) for kind in PLANTS
                if given.get(kind.truth) is not None}
    model = PLANTS.get(model).name if model else None
    order = sorted(sections, key=lambda name: name != (model or PER_JOINT))
    lines = [f'plant: {model}'] if model else []
    for name in order:
        unused = ' (not in use)' if model and name != model else ''
        lines += [f'{name} plant{unused}:', *sections[name], '']
    lines.append(f'controllers: computed torque, Kp = wn^2 = {kp:g} 1/s^2, Kd = 2 wn = {kd:g} '
                 f'1/s (wn {natural_frequency:g} rad/s, critically damped)')
    return '\n'.join(lines)
