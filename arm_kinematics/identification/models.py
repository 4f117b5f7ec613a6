"""
The identification models, by name: ``sysid fit --model``, sysid_node's ``model`` (no ROS).

Each is a :class:`~arm_kinematics.identification.model_kind.ModelKind`; either spelling of a
name is taken (``rigid_body`` is ``rigid-body``). A new model: its module, and a line here.
"""

from __future__ import annotations

from typing import Any

from arm_kinematics.core.registry import Registry
from arm_kinematics.identification.model_kind import ModelKind
from arm_kinematics.identification.per_joint_model import PerJointModel
from arm_kinematics.identification.rigid_body_model import RigidBodyModel

# Every model, the default first. A new model: one line here.
MODELS: Registry[ModelKind] = Registry('model', (PerJointModel(), RigidBodyModel()))
DEFAULT_MODEL = MODELS.names[0]


def kind_of(result: Any) -> ModelKind:
    """Return the kind of a fit result; TypeError for anything else."""
    for kind in MODELS:
        if kind.fits(result):
            return kind
    raise TypeError(f'not a fit: {type(result).__name__}')
