"""
What an identification model is to the rest of the package: the ModelKind protocol (no ROS).

A model kind (``per-joint``, ``rigid-body``; :data:`~arm_kinematics.identification.models.MODELS`)
fits a log, turns the fit into an :class:`IdentifiedModel` that predicts joint torques, writes
and reads its part of a model file (:mod:`~arm_kinematics.identification.model_file`), and
prints its fit. ``arm-kinematics sysid fit/predict`` and sysid_node choose a kind by name and ask
it; they compare no names. A new model: a module with a class implementing :class:`ModelKind`,
and its line in ``MODELS``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional, Protocol

from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np


class ModelFileError(ValueError):
    """A model file that cannot be read or used, with the reason."""


@dataclasses.dataclass(frozen=True)
class IdentifiedModel:
    """
    A fitted model that predicts joint torques [N m] from a log's motion.

    ``kind`` the model's name (MODELS); ``settings`` the differentiator's (window [s], order,
    gap_factor). Rigid-body: ``fit`` (base parameters) and ``model`` (its kinematics);
    per-joint: ``joints`` {joint: {PER_JOINT_KEYS..., holding_torque}}.
    """

    kind: str
    joint_names: tuple[str, ...]
    settings: dict
    fit: Optional[Any] = None
    model: Optional[Any] = None
    joints: Optional[dict] = None

    def predict(self, log: JointLog) -> np.ndarray:
        """
        Return the predicted torque (N, J) [N m] at every sample of the log, joint order.

        NaN where the differentiator has no window (segment ends, short segments). LogError
        naming the joints the log lacks.
        """
        from arm_kinematics.identification.models import MODELS   # the kinds import this module

        missing = [j for j in self.joint_names if j not in log.joint_names]
        if missing:
            raise LogError(f'the model is of joints {", ".join(self.joint_names)}; the log has '
                           f'no {", ".join(missing)}')
        return MODELS.get(self.kind).predict(self, log.select(self.joint_names))


class ModelKind(Protocol):
    """An identification model: how it fits, predicts, is saved, read and printed."""

    name: str                       # as core.registry spells it: 'rigid-body'
    summary: str                    # what it fits, one line (--model's help)
    # Fitted on every joint at once, on the arm's kinematics (the arm config's or a URDF's);
    # sysid_node sums its normal equations live. False: each joint on its own window.
    whole_arm: bool
    methods: tuple[str, ...]        # its fit methods, the default first; () if it has one
    options: frozenset[str]         # sysid fit's options that only this kind takes

    def fits(self, result: Any) -> bool:
        """Return True if ``result`` is a fit of this kind."""

    def fit(self, log: JointLog, kinematics: Any = None, *, method: Optional[str] = None,
            progress: Optional[Callable[[float], None]] = None, **options: Any) -> Any:
        """Fit a log (LogError, ValueError); ``kinematics`` for a whole-arm kind."""

    def identified(self, result: Any, kinematics: Any = None) -> IdentifiedModel:
        """Return the IdentifiedModel of one of its fits."""

    def predict(self, identified: IdentifiedModel, log: JointLog) -> np.ndarray:
        """Return the torques (N, J) [N m] of a log of exactly the model's joints."""

    def to_file(self, identified: IdentifiedModel) -> dict:
        """Return its entries of the model file (beside format, version, model, joints)."""

    def from_file(self, path: Any, data: dict, names: tuple[str, ...],
                  settings: dict) -> IdentifiedModel:
        """Read its entries of a model file (KeyError, ValueError, ModelFileError)."""

    def table(self, result: Any) -> list[str]:
        """Return the text table of one of its fits (lines)."""

    def torque(self, result: Any, identified: IdentifiedModel,
               log: JointLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, list[str]]:
        """Return (times, measured, predicted, title, scores per joint) to plot a fit."""


def filter_settings(settings: dict) -> dict:
    """Return the differentiator's settings as a model file holds them."""
    return {'window': float(settings['window']), 'order': int(settings['order']),
            'gap_factor': float(settings['gap_factor'])}
